"""The one contract of pidlab: request and response models, limits, error wording.

FastAPI validates request bodies with these models and ``pidlab run`` validates its spec
files with the same ones, so both answer a mistake with the same located message:

    limits      the size limits every layer imports
    types       annotated field types (finite numbers, vectors, matrices, tagged unions)
    messages    pydantic errors → ``{"loc", "msg", "type"}`` in the project's wording
    plants      the three ways of naming a plant
    requests    the request bodies (disturbance and controller unions from the core's registries)
    responses   the response models (OpenAPI documentation)
"""

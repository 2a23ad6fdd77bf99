"""The FastAPI application: REST and WebSocket API over the core and the service layer."""

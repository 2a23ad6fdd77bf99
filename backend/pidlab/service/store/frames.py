"""Episode stream frames as stored: numbers packed in binary, JSON text made when read.

A frame is mostly arrays (the decimated ``t``, ``y``, ``u`` and, for the paced stream, the
gains at those samples). Encoding one as JSON costs 80–250 µs of formatting numbers, which
a session paid for every episode on the writer thread whether or not anyone ever read the
frame. Packed, the same frame is the arrays' bytes behind a small JSON skeleton (about
45 % of the text's size) and costs a few microseconds; its text is made the first time a
reader asks for it, and is byte for byte the text the frame's values encode to.

The layout: ``MAGIC``, the skeleton's length (4 bytes, little-endian), the skeleton (the
frame as JSON with each array replaced by ``{"\\u0000array": [dtype, shape]}``), then the
arrays' bytes in the order the skeleton names them. Frames stored as JSON text by
earlier versions are read as they are.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable
from functools import lru_cache, partial
from typing import Any

import numpy as np

from pidlab.core.engine.display import all_finite
from pidlab.core.learning import FRAME_POINTS, SAMPLE_GAINS
from pidlab.core.simulate import FrameBlock, Trajectory
from pidlab.encoding import NonFiniteError, dumps, loads

MAGIC = b"PLF1"
_ARRAY = "\0array"  # a key no frame has: the skeleton's placeholder for an array
#: Stored frames whose text was made lately, kept for the next reader (a class watching
#: one session reads the same frames many times); about 17 kB each.
TEXT_CACHE = 512


def pack(values: dict[str, Any]) -> bytes:
    """The stored form of a frame's ``values`` (numbers must be finite, as in JSON)."""
    arrays: list[np.ndarray] = []

    def strip(value: Any) -> Any:
        if isinstance(value, np.ndarray):
            array = np.ascontiguousarray(value)
            if array.dtype.kind in "fc" and not all_finite(array):
                raise NonFiniteError("non-finite number in an episode frame's arrays")
            arrays.append(array)
            return {_ARRAY: [array.dtype.str, list(array.shape)]}
        if isinstance(value, dict):
            return {k: strip(v) for k, v in value.items()}
        return value

    skeleton = dumps(strip(values))  # refuses a non-finite number outside the arrays
    return b"".join([MAGIC, len(skeleton).to_bytes(4, "little"), skeleton,
                     *(a.tobytes() for a in arrays)])


_F8, _F4 = np.dtype(np.float64).str, np.dtype(np.float32).str


def pack_episode(record: Any, max_points: int = FRAME_POINTS) -> PackedFrame:
    """``PackedFrame(record.to_frame(max_points))``, the same bytes, its arrays packed by one
    compiled loop (:meth:`~pidlab.core.simulate.Trajectory.frame_block`) when the record is
    the engine's (``record.trajectory``) and they are finite: 10–17 µs a frame instead of
    26–63. Anything else takes the general way."""
    trajectory = getattr(record, "trajectory", None)
    block = trajectory.frame_block(max_points) if isinstance(trajectory, Trajectory) else None
    if block is None:
        return PackedFrame(record.to_frame(max_points))
    m, q, p = block.m, block.q, block.p
    head = {"type": "episode", **record.to_dict()}
    skeleton = {**head, "t": {_ARRAY: [_F8, [m]]}, "y": {_ARRAY: [_F4, [m, q]]},
                "u": {_ARRAY: [_F4, [m, p]]}}
    if block.gains:
        spec = {_ARRAY: [_F4, [m, p, q]]}
        skeleton[SAMPLE_GAINS] = {"Kp": spec, "Ki": spec, "Kd": spec}
    text = dumps(skeleton)  # refuses a non-finite number outside the arrays
    blob = b"".join([MAGIC, len(text).to_bytes(4, "little"), text, block.data.tobytes()])
    return PackedFrame.of_blob(blob, partial(_block_values, blob, 8 + len(text), head, block))


def _block_values(blob: bytes, at: int, head: dict[str, Any], block: FrameBlock
                  ) -> dict[str, Any]:
    """:func:`unpack` of :func:`pack_episode`'s ``blob``, from what made it (no skeleton to
    parse): the same values, read-only arrays on the blob's memory."""
    m, q, p = block.m, block.q, block.p
    values = {**head, "t": np.frombuffer(blob, np.float64, m, at)}
    at += 8 * m
    floats = np.frombuffer(blob, np.float32, m * (q + p + (3 * p * q if block.gains else 0)), at)
    values["y"] = floats[:m * q].reshape(m, q)
    values["u"] = floats[m * q:m * (q + p)].reshape(m, p)
    if block.gains:
        gains = floats[m * (q + p):].reshape(3, m, p, q)
        values[SAMPLE_GAINS] = {"Kp": gains[0], "Ki": gains[1], "Kd": gains[2]}
    return values


def unpack(blob: bytes) -> dict[str, Any]:
    """The frame's values (arrays read-only, on ``blob``'s memory) from :func:`pack`'s bytes."""
    if blob[:4] != MAGIC:
        raise ValueError("not a packed episode frame")
    size = int.from_bytes(blob[4:8], "little")
    offset = 8 + size

    def fill(value: Any) -> Any:
        nonlocal offset
        if isinstance(value, dict):
            spec = value.get(_ARRAY)
            if spec is not None and len(value) == 1:
                dtype, shape = np.dtype(spec[0]), tuple(spec[1])
                count = math.prod(shape)
                array = np.frombuffer(blob, dtype, count, offset).reshape(shape)
                offset += count * dtype.itemsize
                return array
            return {k: fill(v) for k, v in value.items()}
        return value

    values: dict[str, Any] = fill(loads(blob[8:8 + size]))
    if offset != len(blob):
        raise ValueError("a packed episode frame's arrays do not fill it")
    return values


@lru_cache(maxsize=TEXT_CACHE)
def _packed_text(blob: bytes) -> str:
    return dumps(unpack(blob)).decode()


def text(stored: str | bytes) -> str:
    """A stored frame as the JSON text the stream sends (packed or, from before, text)."""
    if isinstance(stored, str):
        return stored
    return _packed_text(bytes(stored))


class PackedFrame:
    """One episode's frame on its way to the store and to the live stream's readers.

    Packed at once (cheap); its JSON texts are made on first use and kept, so however many
    readers a live session has, each is encoded once, and not at all when nobody reads it
    before it is stored. :attr:`text` is the frame as stored (what the paced stream reads);
    :attr:`live`, what the live stream sends, is that text without the per-sample gains,
    made without formatting them (a frame carrying them: 69 µs against 237 µs).
    Thread-safe: each text is made under a lock, once.
    """

    __slots__ = ("blob", "_values", "_make", "_text", "_live", "_lock")

    def __init__(self, values: dict[str, Any]) -> None:
        self.blob = pack(values)
        self._values: dict[str, Any] | None = values
        self._make: Callable[[], dict[str, Any]] | None = None
        self._text: str | None = None
        self._live: str | None = None
        self._lock = threading.Lock()

    @classmethod
    def of_blob(cls, blob: bytes, values: Callable[[], dict[str, Any]] | None = None
                ) -> PackedFrame:
        """A frame packed already (:func:`pack_episode`); when a text is first made, its
        values come from ``values()`` (default: unpacked from ``blob``), the same arrays,
        so the same text."""
        frame = cls.__new__(cls)
        frame.blob = blob
        frame._values = None
        frame._make = values
        frame._text = frame._live = None
        frame._lock = threading.Lock()
        return frame

    def _frame(self) -> dict[str, Any]:
        if self._values is None:
            self._values = self._make() if self._make is not None else unpack(self.blob)
            self._make = None
        return self._values

    @property
    def text(self) -> str:
        if self._text is None:
            with self._lock:
                if self._text is None:
                    self._text = dumps(self._frame()).decode()
        return self._text

    @property
    def live(self) -> str:
        if self._live is None:
            with self._lock:
                if self._live is None:
                    values = self._frame()
                    if SAMPLE_GAINS not in values:
                        self._live = self._text or dumps(values).decode()
                        self._text = self._live
                    else:  # the last key (``to_frame``): the rest encodes to the text's head
                        self._live = dumps({k: v for k, v in values.items()
                                            if k != SAMPLE_GAINS}).decode()
        return self._live

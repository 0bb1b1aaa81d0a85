"""placed wire contract for Python (ctypes), for the `iceoryx2` PyPI package, version 0.10.

The same bytes as the Rust types in client/src/wire.rs and the C header include/placed.h
(a test checks every size and offset against Rust). Services live under
<namespace>/<camera>/{frames,localisation,detections,stats}; each has an event service of the
same name that the publisher notifies after each send.
"""

import ctypes

WIRE_VERSION = 1
NO_ID = 2**64 - 1
MAX_BOXES = 128

STATUS_OK, STATUS_REJECTED, STATUS_ERROR = 0, 1, 2
FLAG_FALLBACK, FLAG_LOST, FLAG_UNKNOWN_PLACE, FLAG_NO_EVENT = 1, 2, 4, 8
FLAG_MISS, FLAG_TRUNCATED, FLAG_MODEL_ERROR = 16, 32, 64
FLAG_GENERIC_CHOSEN = 128
LOC_OK, LOC_LOST = 0, 1


class FrameHeader(ctypes.Structure):
    """User header of a frame sample (the pixels are the u8 slice payload)."""

    _fields_ = [
        ("version", ctypes.c_uint32),
        ("pixel_format", ctypes.c_uint32),
        ("width", ctypes.c_uint32),
        ("height", ctypes.c_uint32),
        ("stride", ctypes.c_uint32),
        ("reserved", ctypes.c_uint32),
        ("sequence", ctypes.c_uint64),
        ("timestamp_ns", ctypes.c_uint64),
        ("frame_id", ctypes.c_uint64),
    ]

    @staticmethod
    def type_name() -> str:
        return "placed::FrameHeader"


class Localisation(ctypes.Structure):
    """A localisation event."""

    _fields_ = [
        ("version", ctypes.c_uint32),
        ("state", ctypes.c_uint32),
        ("sequence", ctypes.c_uint64),
        ("timestamp_ns", ctypes.c_uint64),
        ("map_frame", ctypes.c_uint64),
        ("x", ctypes.c_double),
        ("y", ctypes.c_double),
        ("yaw", ctypes.c_double),
        ("has_pose", ctypes.c_uint32),
        ("confidence", ctypes.c_float),
    ]

    @staticmethod
    def type_name() -> str:
        return "placed::Localisation"


class DetBox(ctypes.Structure):
    """One box, image pixels."""

    _fields_ = [
        ("x", ctypes.c_float),
        ("y", ctypes.c_float),
        ("w", ctypes.c_float),
        ("h", ctypes.c_float),
        ("score", ctypes.c_float),
    ]

    @staticmethod
    def type_name() -> str:
        return "placed::DetBox"


class Detections(ctypes.Structure):
    """The boxes of one frame and how they were made."""

    _fields_ = [
        ("version", ctypes.c_uint32),
        ("status", ctypes.c_uint32),
        ("frame_sequence", ctypes.c_uint64),
        ("frame_timestamp_ns", ctypes.c_uint64),
        ("frame_id", ctypes.c_uint64),
        ("localisation_sequence", ctypes.c_uint64),
        ("model_frame", ctypes.c_uint64),
        ("model_index", ctypes.c_uint32),
        ("flags", ctypes.c_uint32),
        ("received_ns", ctypes.c_uint64),
        ("published_ns", ctypes.c_uint64),
        ("lookup_ns", ctypes.c_uint32),
        ("pyramid_ns", ctypes.c_uint32),
        ("score_ns", ctypes.c_uint32),
        ("nms_ns", ctypes.c_uint32),
        ("frames_dropped", ctypes.c_uint64),
        ("n_boxes", ctypes.c_uint32),
        ("reserved", ctypes.c_uint32),
        ("boxes", DetBox * MAX_BOXES),
    ]

    @staticmethod
    def type_name() -> str:
        return "placed::Detections"

    def valid_boxes(self):
        """The boxes in use (a hostile count is clamped)."""
        return [self.boxes[i] for i in range(min(self.n_boxes, MAX_BOXES))]


_U64 = ctypes.c_uint64


class Counters(ctypes.Structure):
    """The daemon's event counters since it started (each only grows while it runs)."""

    _fields_ = [
        (name, _U64)
        for name in (
            "frames_in frames_out frames_dropped frames_rejected loc_events loc_out_of_order "
            "loc_unknown loc_lost loc_rejected model_hits model_misses model_swaps "
            "model_prefetches model_errors fallback_frames"
        ).split()
    ]


class Stats(ctypes.Structure):
    """The daemon's state: the counters (`counters`), latency percentiles, the LRU's size."""

    _fields_ = (
        [("version", ctypes.c_uint32), ("lru_models", ctypes.c_uint32)]
        + [(name, _U64) for name in "sequence timestamp_ns uptime_ns".split()]
        + [("counters", Counters)]
        + [
            (name, _U64)
            for name in (
                "daemon_p50_ns daemon_p99_ns daemon_max_ns e2e_p50_ns e2e_p99_ns e2e_max_ns "
                "lru_bytes"
            ).split()
        ]
    )

    @staticmethod
    def type_name() -> str:
        return "placed::Stats"


def _offsets(cls, prefix="", base=0):
    """{field: offset} of a structure, nested structures' fields as `outer.inner` too."""
    out = {}
    for name, typ in cls._fields_:
        offset = base + getattr(cls, name).offset
        out[prefix + name] = offset
        if isinstance(typ, type) and issubclass(typ, ctypes.Structure):
            out.update(_offsets(typ, f"{prefix}{name}.", offset))
    return out


def layout():
    """{struct: (size, {field: offset})}, for the layout test."""
    return {
        cls.__name__: (ctypes.sizeof(cls), _offsets(cls))
        for cls in (FrameHeader, Localisation, DetBox, Detections, Counters, Stats)
    }


def service_names(namespace="placed", camera="cam0"):
    """The four service names of one camera."""
    base = f"{namespace}/{camera}"
    return {k: f"{base}/{k}" for k in ("frames", "localisation", "detections", "stats")}

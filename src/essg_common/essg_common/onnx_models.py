"""ONNX files of our networks: their metadata (the checkpoint they were exported from) and their sessions.

A network whose inference is convolutions runs on onnxruntime's CPU provider, which on these
machines is several times faster than torch for one small image (the policy's encoder: 1.1 ms
against 3.9 ms per 96x96 thumbnail, one thread) and imports in 0.25 s instead of 2.6 s. The
exports are made by torch (training side); reading and running them needs neither torch nor onnx.
"""
from __future__ import annotations

from pathlib import Path


def add_metadata(path: str | Path, metadata: dict[str, str]) -> None:
    """Write ``metadata`` into an ONNX file's metadata_props (in place)."""
    import onnx  # noqa: PLC0415  heavy: onnx (export only)
    proto = onnx.load(str(path))
    for key, value in metadata.items():
        entry = proto.metadata_props.add()
        entry.key, entry.value = key, str(value)
    onnx.save(proto, str(path))


def cpu_session(path: str | Path, threads: int, error: type[Exception]):
    """An onnxruntime session of ``path`` on the CPU provider with ``threads`` intra-op threads (0: one per
    core); ``error`` when onnxruntime cannot load the file."""
    import onnxruntime as ort  # noqa: PLC0415  heavy: onnxruntime
    options = ort.SessionOptions()
    if threads:
        options.intra_op_num_threads = threads
        options.inter_op_num_threads = 1
    options.log_severity_level = 3
    try:
        return ort.InferenceSession(str(path), options, providers=['CPUExecutionProvider'])
    except Exception as exc:  # onnxruntime raises its own exception types
        raise error(f'onnxruntime cannot load {path}: {exc}') from None


def session_metadata(session) -> dict[str, str]:
    """The metadata_props of a session's model."""
    return dict(session.get_modelmeta().custom_metadata_map)

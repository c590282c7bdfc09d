"""Output paths of the commands: checked before the work, and the resolved configuration beside them."""

from __future__ import annotations

from pathlib import Path

from ..errors import InputError

__all__ = ["output_path", "write_resolved_config"]


def write_resolved_config(cfg, out: Path) -> Path:
    """The resolved configuration tree as YAML beside ``out``: ``<stem>_config.yaml``."""
    from ..config import dump_yaml

    path = out.with_name(f"{out.stem}_config.yaml")
    path.write_text("# the configuration in force for this run (visfm --config accepts this file)\n" + dump_yaml(cfg))
    return path


def output_path(out) -> Path:
    """``--out``: a file path whose folder exists or can be created (checked before the run, not after it)."""
    out = Path(out)
    if out.is_dir():
        raise InputError("--out", "a file path for the TUM trajectory", f"{str(out)!r} is a folder")
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError("--out", "a path whose folder exists or can be created",
                         f"{str(out)!r} ({type(exc).__name__}: {exc})") from None
    return out

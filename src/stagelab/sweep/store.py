"""Sweep storage: the netCDF result file (atomic) and the sidecar of finished chunks that makes a sweep resumable.

See :mod:`stagelab.sweep` (Resume).
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import os
import shutil
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from stagelab.errors import StageConfigError, StagelabError
from stagelab.fileio import atomic_write, atomic_write_bytes
from stagelab.sweep.plan import Plan

__all__ = ["SweepError", "Sidecar", "signature", "fingerprint", "differences", "assemble", "netcdf_engine", "write_netcdf", "read_netcdf"]


class SweepError(StagelabError, RuntimeError):
    """A sweep cannot run or resume (e.g. a sidecar of a different sweep)."""


def signature(plan: Plan, evaluate: Callable, metrics: Sequence[str], chunk_size: int) -> dict[str, Any]:
    """What identifies a sweep for resume: the plan, the evaluation function (stage and options), the metrics, the chunk size."""
    ev = evaluate.fingerprint() if hasattr(evaluate, "fingerprint") else repr(evaluate)
    return {"plan": plan.describe(), "evaluate": ev, "metrics": list(metrics), "chunk_size": chunk_size}


def fingerprint(plan: Plan, evaluate: Callable, metrics: Sequence[str], chunk_size: int) -> str:
    """Identifies a sweep for resume: a hash of its :func:`signature`."""
    return _hash(signature(plan, evaluate, metrics, chunk_size))


def _hash(sig: Mapping[str, Any]) -> str:
    return hashlib.sha256(json.dumps(sig, sort_keys=True, default=str).encode()).hexdigest()


def _plan_text(plan: Mapping[str, Any]) -> str:
    """A plan in a few words: ``121-point grid over fo (11), cm (11)``, ``50 random designs over fo, cm (seed 0)``."""
    if plan.get("kind") == "grid":
        axes = plan.get("axes", [])
        n = math.prod(len(a.get("values", [])) for a in axes)
        return f"{n}-point grid over " + ", ".join(f"{a.get('name')} ({len(a.get('values', []))})" for a in axes)
    names = ", ".join(str(r.get("name")) for r in plan.get("ranges", []))
    return f"{plan.get('n')} random designs over {names} (seed {plan.get('seed')})"


def differences(stored: Mapping[str, Any] | None, requested: Mapping[str, Any]) -> list[str]:
    """What differs between a stored sweep :func:`signature` and the requested one, in a few words each."""
    if not stored:
        return ["its fingerprint (the file has no signature to compare)"]
    stored = json.loads(json.dumps(stored, default=str))
    requested = json.loads(json.dumps(requested, default=str))
    out = []
    if stored.get("plan") != requested.get("plan"):
        a, b = _plan_text(stored.get("plan", {})), _plan_text(requested.get("plan", {}))
        out.append(f"plan: stored {a}, requested {b}" if a != b else f"plan: the values of {a.split(' over ')[-1]} differ")
    if stored.get("evaluate") != requested.get("evaluate"):
        try:
            old, new = json.loads(stored["evaluate"]), json.loads(requested["evaluate"])
            keys = sorted(k for k in set(old) | set(new) if old.get(k) != new.get(k))
        except (TypeError, ValueError, KeyError, AttributeError):
            keys = []
        what = ", ".join(keys) or "the evaluation function"
        out.append(f"evaluation: {what} {'differ' if len(keys) > 1 else 'differs'}")
    if stored.get("metrics") != requested.get("metrics"):
        out.append(f"metrics: stored {', '.join(stored.get('metrics') or [])}, requested {', '.join(requested['metrics'])}")
    if stored.get("chunk_size") != requested.get("chunk_size"):
        out.append(f"chunk size: stored {stored.get('chunk_size')}, requested {requested.get('chunk_size')}")
    return out or ["its fingerprint"]


class Sidecar:
    """Finished chunks of an unfinished sweep (``FILE.nc.parts/``)."""

    def __init__(self, out: Path, sig: Mapping[str, Any], n_chunks: int, resume: bool) -> None:
        self.dir = out.with_name(out.name + ".parts")
        self.n_chunks = n_chunks
        self.fingerprint = _hash(sig)
        manifest = self.dir / "manifest.json"
        if self.dir.exists():
            old = None
            try:
                old = json.loads(manifest.read_text())
            except (OSError, ValueError):
                pass
            if resume and old is not None and old.get("fingerprint") != self.fingerprint:
                raise SweepError(
                    f"--resume: {self.dir} holds chunks of a different sweep ({'; '.join(differences(old.get('signature'), sig))}); "
                    "run without --resume to start afresh, or delete it"
                )
            if not resume or old is None:
                shutil.rmtree(self.dir)
        self.dir.mkdir(parents=True, exist_ok=True)
        if not manifest.exists():
            atomic_write_bytes(manifest, json.dumps({"fingerprint": self.fingerprint, "n_chunks": n_chunks,
                                                     "signature": sig}, default=str).encode())

    def path(self, i: int) -> Path:
        return self.dir / f"chunk_{i:06d}.npz"

    def load(self, i: int, metrics: Sequence[str]) -> dict[str, np.ndarray] | None:
        p = self.path(i)
        if not p.exists():
            return None
        try:
            with np.load(p) as z:
                return {m: np.array(z[m]) for m in metrics}
        except Exception:  # a torn file is recomputed
            return None

    def save(self, i: int, result: Mapping[str, np.ndarray]) -> None:
        buf = io.BytesIO()
        np.savez(buf, **result)
        try:
            atomic_write_bytes(self.path(i), buf.getvalue())
        except StageConfigError as exc:  # a full disk, a quota: the chunks written so far stay
            raise self.write_failed(exc) from None

    def write_failed(self, exc: StageConfigError) -> SweepError:
        """The error of a write that failed part-way: what failed, what is kept, and how to go on."""
        done = len(list(self.dir.glob("chunk_*.npz")))
        return SweepError(f"{exc.message}; {done} of {self.n_chunks} chunks are finished and kept in {str(self.dir)!r}: "
                          "make room, then the same command with --resume goes on from them")

    def remove(self) -> None:
        shutil.rmtree(self.dir, ignore_errors=True)


def assemble(plan: Plan, flat, metrics, attrs, metric_attrs, sig, chunk_size, version):
    """The Dataset of a finished sweep: one variable per metric over the plan's dimensions, attributes cleaned for netCDF."""
    import xarray as xr  # xarray is heavy: kept off the import path

    shape = plan.result_shape()
    data_vars = {m: (plan.dims, flat[m].reshape(shape), dict(metric_attrs.get(m, {}))) for m in metrics}
    ds = xr.Dataset(data_vars=data_vars, coords=plan.coords())
    clean = {}
    for k, v in {**attrs}.items():
        clean[k] = _attr(v)
    clean["stagelab_version"] = version
    clean["plan"] = json.dumps(plan.describe(), default=str)
    clean["fingerprint"] = _hash(sig)
    clean["signature"] = json.dumps(sig, default=str)
    clean["chunk_size"] = int(chunk_size)
    ds.attrs.update(clean)
    return ds


def _attr(v: Any) -> Any:
    """netCDF attributes are numbers or strings."""
    if isinstance(v, bool):
        return int(v)
    if isinstance(v, (int, float, str, np.integer, np.floating)):
        return v
    return json.dumps(v, default=str)


def netcdf_engine() -> str:
    """``"h5netcdf"`` (netCDF4/HDF5) when h5py is installed, else ``"scipy"`` (netCDF3)."""
    try:
        import h5netcdf  # noqa: F401  (h5netcdf and h5py are heavy: probed only when a file is written or read)
        import h5py  # noqa: F401
    except ImportError:
        return "scipy"
    return "h5netcdf"


def write_netcdf(ds, path: str | os.PathLike) -> Path:
    """Write ``ds`` to ``path`` atomically: temporary file, then rename.

    The engine is h5netcdf (netCDF4); without h5py installed (h5netcdf needs
    it to write) the file is written as netCDF3 by scipy instead, which
    :func:`read_netcdf` reads the same way.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    clean = ds.copy()
    clean.attrs = {k: _attr(v) for k, v in ds.attrs.items() if not k.startswith("_")}
    return atomic_write(path, lambda tmp: clean.to_netcdf(tmp, engine=netcdf_engine()))


def read_netcdf(path: str | os.PathLike):
    """Read a sweep written by :func:`write_netcdf` into memory (file closed)."""
    import xarray as xr  # xarray is heavy: kept off the import path

    engine = netcdf_engine()
    with open(path, "rb") as fh:
        if not fh.read(4).startswith(b"\x89HDF"):
            engine = "scipy"  # a netCDF3 file
    with xr.open_dataset(path, engine=engine) as ds:
        return ds.load()

r"""Export and load linear models: MATLAB ``.mat`` (scipy.io) and NumPy ``.npz``.

Both formats hold the same fields (see the README for the full list):

* ``A, B, C, D`` (and ``E`` for a descriptor system), float64;
* ``states, inputs, outputs``: names (a cell array in .mat, a unicode array in .npz);
* ``dt``: 0 for continuous time, the sample time otherwise;
* ``n_finite``: a descriptor's number of finite eigenvalues (−1 if unknown or a state space);
* ``kind``: ``"statespace"`` or ``"descriptor"``;
* ``q0, qd0, u0, lambda0, y0`` and ``coordinates``: the operating point;
* ``model, method, options, parameters``: where the model came from (options and
  parameters as JSON text);
* ``reduction``: how the state space was realised (``direct``, ``qz``, ``nullspace``, ``modal``);
* ``notes``: the result's notes (JSON list of ``{"kind", "message"}``);
* ``linexport_version`` and ``linexport_format`` (``"linexport-export/1"``), by which
  :func:`load` recognises its files.

Files are written atomically: to a temporary file in the target directory,
flushed and fsync'ed, then renamed over the target, so a failed write leaves
no partial file and never half-overwrites an existing one.  An existing file
is only replaced with ``overwrite=True``.  ``.npz`` files are read with
``allow_pickle=False``.
"""

from __future__ import annotations

import json
import pathlib
import zipfile

import numpy as np
import scipy.io

from ..errors import ExportError, LinexportError, MethodError
from .atomic import atomic_target, file_path
from ..systems import DescriptorSystem, descriptor
from ..version import __version__

__all__ = ["FORMAT", "export", "load", "metadata"]

FORMAT = "linexport-export/1"
_META_ARRAYS = ("q0", "qd0", "u0", "lambda0", "y0")


def metadata(system) -> dict:
    """The linexport metadata carried by a StateSpace or DescriptorSystem (may be empty)."""
    if isinstance(system, DescriptorSystem):
        return dict(system.metadata)
    return dict(getattr(system, "linexport_metadata", {}) or {})


def _fields(system, outputs=None, reduction: str = "auto") -> dict:
    from ..linearize.result import Linearization

    if (outputs is not None or reduction != "auto") and not isinstance(system, Linearization):
        raise ExportError("export: outputs and reduction apply to a Linearization; a StateSpace or "
                          "DescriptorSystem has its own")
    if isinstance(system, Linearization):
        try:
            real = system.realization(outputs, reduction)
        except MethodError as exc:
            raise ExportError(f"export: {exc}") from None
        meta = system.realization_metadata(real, outputs)
        mats = {"A": real.A, "B": real.B, "C": real.C, "D": real.D}
        names = (real.states, system.inputs, [system.outputs[i] for i in system.output_indices(outputs)])
        kind, dt, n_finite = "statespace", 0.0, -1
    elif isinstance(system, DescriptorSystem):
        meta = metadata(system)
        mats = {"E": system.E, "A": system.A, "B": system.B, "C": system.C, "D": system.D}
        names = (system.states, system.inputs, system.outputs)
        kind, dt = "descriptor", 0.0
        n_finite = -1 if system.n_finite is None else int(system.n_finite)
    else:
        import control as ct

        if not isinstance(system, ct.StateSpace):
            raise ExportError(f"export: expected a control.StateSpace, a linexport.DescriptorSystem or a "
                              f"linexport.Linearization, received {type(system).__name__}")
        meta = metadata(system)
        mats = {"A": system.A, "B": system.B, "C": system.C, "D": system.D}
        names = (system.state_labels, system.input_labels, system.output_labels)
        kind, n_finite = "statespace", -1
        dt = 0.0 if system.dt in (0, None) else float(True if system.dt is True else system.dt)
    for key, value in mats.items():
        value = np.asarray(value)
        if np.iscomplexobj(value) or not np.all(np.isfinite(value)):
            raise ExportError(f"export: matrix {key} must be real and finite (it has "
                              f"{'complex' if np.iscomplexobj(value) else 'NaN or infinite'} entries)")
    out = {k: np.array(v, dtype=float) for k, v in mats.items()}
    out.update(states=list(names[0]), inputs=list(names[1]), outputs=list(names[2]), dt=dt, kind=kind,
               model=str(meta.get("model", "")), method=str(meta.get("method", "")),
               options=json.dumps(meta.get("options", {})), parameters=json.dumps(meta.get("parameters", {})),
               notes=json.dumps(meta.get("notes", [])), reduction=str(meta.get("reduction", "")),
               coordinates=list(meta.get("coordinates", [])), linexport_version=__version__,
               linexport_format=FORMAT, n_finite=float(n_finite))
    for key in _META_ARRAYS:
        out[key] = np.array(meta.get(key, []), dtype=float).ravel()
    return out


class _Unholdable(Exception):
    """A well-formed file whose plant python-control cannot represent (internal)."""


def _names(x) -> np.ndarray:
    return np.array([str(s) for s in x], dtype=np.str_)


def export(system, path, *, overwrite: bool = False, outputs=None, reduction: str = "auto") -> pathlib.Path:
    """Write ``system`` to ``path`` (``.mat``, ``.npz`` or ``.fmu``, from the suffix), atomically.

    ``.fmu``: an FMI 2.0 FMU (model exchange and co-simulation) of a continuous StateSpace
    (:func:`linexport.export.fmi.export_fmu`, which has more options: FMI 3.0, one interface, absolute values).

    Parameters
    ----------
    system : control.StateSpace, DescriptorSystem or Linearization
        From ``Linearization.to_statespace()`` / ``to_descriptor()``, or the Linearization itself, realised
        as ``to_statespace`` would (:meth:`~linexport.Linearization.realization`: also a plant without
        inputs and with one output, which python-control 0.10 cannot hold).
    path : str or Path
        Target file; its directory must exist.
    overwrite : bool
        Replace an existing file (atomically).  Without it an existing file is an error.
    outputs, reduction
        For a Linearization: as :meth:`~linexport.Linearization.to_statespace`.
    """
    path = file_path(path, "export")
    suffix = path.suffix.lower()
    if suffix == ".fmu":
        from .fmi import export_fmu

        return export_fmu(system, path, overwrite=overwrite, outputs=outputs, reduction=reduction)
    if suffix not in (".mat", ".npz"):
        raise ExportError(f"export: expected a .mat, .npz or .fmu file name, received {path.name!r}")
    if path.exists() and not overwrite:
        raise ExportError(f"export: {path} exists; pass overwrite=True (--overwrite) to replace it")
    if not path.parent.is_dir():
        raise ExportError(f"export: directory {path.parent} does not exist")
    fields = _fields(system, outputs, reduction)
    try:
        with atomic_target(path) as fh:
            if suffix == ".mat":
                mat = dict(fields)
                for key in ("states", "inputs", "outputs", "coordinates"):
                    cell = np.empty((len(mat[key]),), dtype=object)
                    cell[:] = mat[key]
                    mat[key] = cell
                scipy.io.savemat(fh, mat, do_compression=False, oned_as="column")
            else:
                npz = {k: (_names(v) if k in ("states", "inputs", "outputs", "coordinates") else
                           np.array(v) if not isinstance(v, np.ndarray) else v) for k, v in fields.items()}
                np.savez(fh, **npz)
    except OSError as exc:
        raise ExportError(f"export: cannot write {path}: {exc.strerror or exc}") from None
    return path


def _text(x) -> str:
    x = np.asarray(x)
    return str(x.item()) if x.size == 1 else "" if x.size == 0 else str(x.ravel()[0])


def _name_list(x) -> list[str]:
    x = np.asarray(x, dtype=object).ravel()
    out = []
    for item in x:
        item = np.asarray(item)
        out.append(str(item.item()) if item.size == 1 else "".join(map(str, item.ravel())))
    return out


def read_notes(path) -> list[dict]:
    """The notes a linexport export carries (``.mat``/``.npz``: its ``notes`` field; ``.fmu``: its
    annotation's), without building the system it holds."""
    path = file_path(path, "read_notes")
    if path.suffix.lower() == ".fmu":
        from .fmi import read_annotation

        return list(read_annotation(path).get("notes", []))
    try:
        if path.suffix.lower() == ".mat":
            raw = scipy.io.loadmat(path, squeeze_me=False, chars_as_strings=True)
        else:
            with np.load(path, allow_pickle=False) as z:
                raw = {k: z[k] for k in z.files}
        return list(json.loads(_text(raw["notes"])))
    except (ValueError, OSError, EOFError, KeyError, zipfile.BadZipFile, scipy.io.matlab.MatReadError) as exc:
        raise ExportError(f"{path}: no readable linexport notes ({exc})") from None


def load(path):
    """Read a linexport export back: a control.StateSpace (with ``linexport_metadata``) or a DescriptorSystem."""
    import control as ct

    path = file_path(path, "load")
    if not path.is_file():
        raise ExportError(f"load: no such file {path}")
    try:
        if path.suffix.lower() == ".mat":
            raw = scipy.io.loadmat(path, squeeze_me=False, chars_as_strings=True)
            get = {k: v for k, v in raw.items() if not k.startswith("__")}
        elif path.suffix.lower() == ".npz":
            with np.load(path, allow_pickle=False) as z:
                get = {k: z[k] for k in z.files}
        else:
            raise ExportError(f"load: expected a .mat or .npz file, received {path.name!r}")
    except (ValueError, OSError, EOFError, zipfile.BadZipFile, scipy.io.matlab.MatReadError) as exc:
        raise ExportError(f"load: {path} is not a readable .mat/.npz file ({exc})") from None
    if _text(get.get("linexport_format", "")) != FORMAT:
        raise ExportError(f"load: {path} is not a linexport export (no linexport_format = {FORMAT!r})")
    try:
        mats = {}
        for k in ("A", "B", "C", "D", *(("E",) if "E" in get else ())):
            value = np.asarray(get[k])
            if np.iscomplexobj(value) or value.dtype.kind not in "fiu" or not np.all(np.isfinite(value)):
                raise ValueError(f"matrix {k} is not real and finite")
            mats[k] = np.array(value, dtype=float)
        n, nu, ny = mats["A"].shape[0], mats["B"].shape[1], mats["C"].shape[0]
        names = [_name_list(get[k]) if np.asarray(get[k]).size else [] for k in ("states", "inputs", "outputs")]
        meta = {"model": _text(get["model"]), "method": _text(get["method"]),
                "options": json.loads(_text(get["options"]) or "{}"),
                "parameters": json.loads(_text(get["parameters"]) or "{}"),
                "notes": json.loads(_text(get.get("notes", "")) or "[]"),
                "reduction": _text(get.get("reduction", "")),
                "coordinates": _name_list(get["coordinates"]) if np.asarray(get["coordinates"]).size else [],
                "linexport_version": _text(get["linexport_version"])}
        for key in _META_ARRAYS:
            meta[key] = np.array(get[key], dtype=float).ravel()
        kind, dt = _text(get["kind"]), float(np.asarray(get["dt"]).ravel()[0])
        n_finite = int(np.asarray(get.get("n_finite", -1)).ravel()[0])
        if kind not in ("statespace", "descriptor"):
            raise ValueError(f"kind {kind!r}")
        if not (np.isfinite(dt) and dt >= 0):
            raise ValueError(f"dt = {dt}")
        if kind == "descriptor":
            return descriptor(mats["E"], mats["A"], mats["B"], mats["C"], mats["D"],
                              states=names[0], inputs=names[1], outputs=names[2],
                              n_finite=None if n_finite < 0 else n_finite, metadata=meta)
        if nu == 0 and ny == 1:  # python-control 0.10 reads the 1 x 0 D as empty: a plant it cannot hold
            raise _Unholdable
        sys = ct.ss(mats["A"], mats["B"], mats["C"], mats["D"], dt if dt > 0 else 0,
                    states=names[0] or n, inputs=names[1] or nu, outputs=names[2] or ny)
    except _Unholdable:
        raise ExportError(f"load: {path} holds a plant without inputs and with one output, which python-control "
                          "0.10 cannot hold as a StateSpace (it reads the 1 x 0 matrices as empty); its A and C "
                          "are in the file (numpy.load / scipy.io.loadmat)") from None
    except (KeyError, ValueError, IndexError, TypeError, ct.ControlDimension, ct.ControlArgument,
            LinexportError) as exc:
        raise ExportError(f"load: {path} is a damaged linexport export ({exc})") from None
    sys.linexport_metadata = meta
    return sys

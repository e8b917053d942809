"""Pattern files: the ``liptrack-pattern`` CSV format, and a cache of generated patterns.

Format (version 1), UTF-8 text, documented in docs/pattern-format.md::

    # liptrack-pattern 1
    # name: walk
    # dt: 0.005
    # z_c: 0.87
    # samples: 2700
    # meta: {"gait": {...}, "land_t": [...], ...}        (JSON, optional)
    t,support,swing,zmp_x,zmp_y,com_x,com_y,com_z,comv_x,comv_y,comv_z,pb_x,...,q_r_hip_yaw,...
    0.000,double,,0.015,0.0,...

One row per control period. Columns (SI units, world frame of the pattern,
quaternions w, x, y, z): ``t`` s; ``support`` double|right|left; ``swing``
progress 0..1 through the current swing, empty in double support; ``zmp_x,
zmp_y``; ``com_*``; ``comv_*``; pelvis ``pb_*`` and ``qb_w..qb_z``; chest
``qc_*``; right sole ``pr_*``, ``qr_*``; left sole ``pl_*``, ``ql_*``; then one
``q_<joint>`` per joint of the wire's JOINT_NAMES, rad. Any order of columns is
accepted; every column must be present. The ``samples`` line lets a reader
detect a truncated file.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from controller.motion.pattern import SUPPORT_NAMES, Pattern
from liptrack import wire

FORMAT = "liptrack-pattern"
VERSION = 1


class PatternFileError(ValueError):
    """A pattern file that cannot be read; the message says where and why."""


def _cols() -> list[str]:
    c = ["t", "support", "swing", "zmp_x", "zmp_y"]
    c += [f"com_{a}" for a in "xyz"] + [f"comv_{a}" for a in "xyz"]
    c += [f"pb_{a}" for a in "xyz"] + [f"qb_{a}" for a in "wxyz"] + [f"qc_{a}" for a in "wxyz"]
    c += [f"pr_{a}" for a in "xyz"] + [f"qr_{a}" for a in "wxyz"]
    c += [f"pl_{a}" for a in "xyz"] + [f"ql_{a}" for a in "wxyz"]
    c += [f"q_{n}" for n in wire.JOINT_NAMES]
    return c


COLUMNS = _cols()


def save_csv(pattern: Pattern, path: str | Path) -> None:
    """Write ``pattern`` in the liptrack-pattern CSV format."""
    p = Path(path)
    n = pattern.n
    swing = pattern.swing if pattern.swing is not None else np.full(n, np.nan)
    num = np.hstack(
        [
            pattern.t[:, None],
            swing[:, None],
            pattern.zmp,
            pattern.com,
            pattern.com_vel,
            pattern.p_b,
            pattern.quat_b,
            pattern.quat_c,
            pattern.p_r,
            pattern.quat_r,
            pattern.p_l,
            pattern.quat_l,
            pattern.joints,
        ]
    )
    meta = dict(pattern.meta)
    meta["footsteps"] = [[f.side, f.x, f.y, f.yaw] for f in pattern.footsteps]
    buf = io.StringIO()
    buf.write(f"# {FORMAT} {VERSION}\n# name: {pattern.name}\n# dt: {pattern.dt:.9g}\n# z_c: {pattern.z_c:.9g}\n")
    buf.write(f"# samples: {n}\n# meta: {json.dumps(meta)}\n")
    buf.write(",".join(COLUMNS) + "\n")
    for k in range(n):
        row = num[k]
        sw = "" if math.isnan(row[1]) else f"{row[1]:.6g}"
        vals = [f"{row[0]:.6f}", SUPPORT_NAMES[int(pattern.support[k])], sw] + [f"{v:.9g}" for v in row[2:]]
        buf.write(",".join(vals) + "\n")
    tmp = p.with_name(p.name + ".tmp")
    tmp.write_text(buf.getvalue())
    os.replace(tmp, p)


def load_csv(path: str | Path) -> Pattern:
    """Read a liptrack-pattern CSV file; raises :class:`PatternFileError`."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise PatternFileError(f"{p}: cannot read: {e}") from None
    lines = text.splitlines()
    header: dict[str, str] = {}
    i = 0
    while i < len(lines) and lines[i].startswith("#"):
        body = lines[i][1:].strip()
        if i == 0:
            if not body.startswith(FORMAT):
                raise PatternFileError(f"{p}:1: not a {FORMAT} file (first line must be '# {FORMAT} {VERSION}')")
            try:
                ver = int(body.split()[1])
            except (IndexError, ValueError):
                raise PatternFileError(f"{p}:1: missing format version") from None
            if ver != VERSION:
                raise PatternFileError(f"{p}:1: format version {ver}, this liptrack reads {VERSION}")
        elif ":" in body:
            k, v = body.split(":", 1)
            header[k.strip()] = v.strip()
        i += 1
    if not lines or not lines[0].startswith("#"):
        raise PatternFileError(f"{p}:1: not a {FORMAT} file (first line must be '# {FORMAT} {VERSION}')")
    for key in ("dt", "samples"):
        if key not in header:
            raise PatternFileError(f"{p}: header line '# {key}: ...' is missing")
    try:
        dt = float(header["dt"])
        expected = int(header["samples"])
        z_c = float(header.get("z_c", "0.87"))
    except ValueError as e:
        raise PatternFileError(f"{p}: bad header value: {e}") from None
    if not (0.0005 <= dt <= 0.05):
        raise PatternFileError(f"{p}: dt {dt} s is out of range [0.0005, 0.05]")
    if i >= len(lines):
        raise PatternFileError(f"{p}: no column header line")
    reader = csv.reader(lines[i:])
    cols = next(reader)
    missing = [c for c in COLUMNS if c not in cols]
    if missing:
        raise PatternFileError(
            f"{p}:{i + 1}: missing columns: {', '.join(missing[:8])}" + (" ..." if len(missing) > 8 else "")
        )
    idx = {c: cols.index(c) for c in COLUMNS}
    rows: list[list[str]] = []
    for r in reader:
        if r:
            rows.append(r)
    n = len(rows)
    if n != expected:
        raise PatternFileError(f"{p}: {n} samples, the header says {expected} (truncated file?)")
    if n < 2:
        raise PatternFileError(f"{p}: a pattern needs at least 2 samples")
    num_cols = [c for c in COLUMNS if c not in ("support", "swing")]
    data = np.empty((n, len(num_cols)))
    support = np.empty(n, dtype=np.int8)
    swing = np.full(n, np.nan)
    names = {s: k for k, s in enumerate(SUPPORT_NAMES)}
    for k, r in enumerate(rows):
        line = i + 2 + k
        if len(r) != len(cols):
            raise PatternFileError(f"{p}:{line}: {len(r)} fields, expected {len(cols)} (truncated line?)")
        s = r[idx["support"]].strip()
        if s not in names:
            raise PatternFileError(f"{p}:{line}: support must be double, right or left, got {s!r}")
        support[k] = names[s]
        sw = r[idx["swing"]].strip()
        if sw:
            try:
                swing[k] = float(sw)
            except ValueError:
                raise PatternFileError(f"{p}:{line}: swing {sw!r} is not a number") from None
        for j, c in enumerate(num_cols):
            try:
                v = float(r[idx[c]])
            except ValueError:
                raise PatternFileError(f"{p}:{line}: column {c}: {r[idx[c]]!r} is not a number") from None
            if not math.isfinite(v):
                raise PatternFileError(f"{p}:{line}: column {c} is not finite")
            data[k, j] = v
    col = {c: data[:, j] for j, c in enumerate(num_cols)}

    def vec(prefix: str, axes: str) -> np.ndarray:
        return np.stack([col[f"{prefix}_{a}"] for a in axes], axis=1)

    t = col["t"]
    if np.any(np.abs(np.diff(t) - dt) > 1e-4):
        k = int(np.argmax(np.abs(np.diff(t) - dt) > 1e-4))
        raise PatternFileError(f"{p}:{i + 3 + k}: time step {t[k + 1] - t[k]:.6f} s differs from dt {dt} s")
    quats = {}
    for q in ("qb", "qc", "qr", "ql"):
        Q = vec(q, "wxyz")
        norms = np.linalg.norm(Q, axis=1)
        if np.any(np.abs(norms - 1.0) > 1e-3):
            k = int(np.argmax(np.abs(norms - 1.0) > 1e-3))
            raise PatternFileError(f"{p}:{i + 2 + k}: quaternion {q} is not unit (norm {norms[k]:.4f})")
        quats[q] = Q / norms[:, None]
    joints = np.stack([col[f"q_{nm}"] for nm in wire.JOINT_NAMES], axis=1)
    meta: dict[str, Any] = {}
    if "meta" in header:
        try:
            meta = json.loads(header["meta"])
        except json.JSONDecodeError as e:
            raise PatternFileError(f"{p}: header meta is not JSON: {e}") from None
    from controller.motion.footsteps import Footstep

    steps = [Footstep(s[0], float(s[1]), float(s[2]), float(s[3])) for s in meta.pop("footsteps", [])]
    return Pattern(
        name=header.get("name", p.stem),
        dt=dt,
        z_c=z_c,
        t=t - t[0],
        joints=joints,
        p_b=vec("pb", "xyz"),
        quat_b=quats["qb"],
        quat_c=quats["qc"],
        p_r=vec("pr", "xyz"),
        quat_r=quats["qr"],
        p_l=vec("pl", "xyz"),
        quat_l=quats["ql"],
        zmp=vec("zmp", "xy"),
        com=vec("com", "xyz"),
        com_vel=vec("comv", "xyz"),
        support=support,
        swing=swing,
        footsteps=steps,
        meta=meta,
    )


# ----------------------------------------------------------------------------
# cache of generated patterns (npz, keyed by what determines them)
# ----------------------------------------------------------------------------
def cache_dir() -> Path:
    base = os.environ.get("LIPTRACK_CACHE") or os.path.join(
        os.environ.get("XDG_CACHE_HOME", os.path.expanduser("~/.cache")), "liptrack"
    )
    return Path(base) / "patterns"


def cache_key(name: str, params: dict[str, Any], model_bytes: bytes, code_version: str) -> str:
    h = hashlib.sha256()
    h.update(json.dumps({"name": name, "params": params, "v": code_version}, sort_keys=True).encode())
    h.update(model_bytes)
    return h.hexdigest()[:24]


_ARRAYS = (
    "t",
    "joints",
    "p_b",
    "quat_b",
    "quat_c",
    "p_r",
    "quat_r",
    "p_l",
    "quat_l",
    "zmp",
    "com",
    "com_vel",
    "support",
    "swing",
)


def save_npz(pattern: Pattern, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    meta = dict(pattern.meta)
    meta["footsteps"] = [[f.side, f.x, f.y, f.yaw] for f in pattern.footsteps]
    tmp = path.with_name(path.name + ".tmp.npz")
    np.savez(
        tmp,
        **{a: getattr(pattern, a) for a in _ARRAYS},
        header=np.array(json.dumps({"name": pattern.name, "dt": pattern.dt, "z_c": pattern.z_c, "meta": meta})),
    )
    os.replace(tmp, path)


def load_npz(path: Path) -> Pattern:
    from controller.motion.footsteps import Footstep

    with np.load(path) as z:
        h = json.loads(str(z["header"]))
        arrays = {a: z[a] for a in _ARRAYS}
    meta = h["meta"]
    steps = [Footstep(s[0], float(s[1]), float(s[2]), float(s[3])) for s in meta.pop("footsteps", [])]
    return Pattern(name=h["name"], dt=h["dt"], z_c=h["z_c"], footsteps=steps, meta=meta, **arrays)


GENERATOR_VERSION = "2"
LIPM_SANITY_M = 0.1
"""A generated pattern whose CoM and ZMP break the LIPM equation by more is refused, m."""


def lipm_error(pattern: Pattern) -> float:
    """Largest distance (m) between the ZMP and x - (z_c / g) x'' of the CoM."""
    x = pattern.com[:, :2]
    if len(x) < 3:
        return 0.0
    acc = (x[2:] - 2 * x[1:-1] + x[:-2]) / (pattern.dt * pattern.dt)
    return float(np.linalg.norm(x[1:-1] - (pattern.z_c / 9.81) * acc - pattern.zmp[1:-1], axis=1).max())


def _generator_source_hash() -> str:
    """The cache is keyed by the generator's own source too: edit it, regenerate."""
    h = hashlib.sha256()
    here = Path(__file__).resolve().parent
    for name in ("pattern.py", "preview.py", "footsteps.py", "kinematics.py", "pattern_io.py"):
        h.update((here / name).read_bytes())
    return h.hexdigest()[:16]


def cached_path(name: str, dt: float = 0.005, duration_s: float | None = None, **overrides: Any) -> Path:
    """Where :func:`builtin_cached` keeps this built-in pattern (it may not exist yet)."""
    from dataclasses import asdict, replace

    from controller.motion.kinematics import ROBOT_XML
    from controller.motion.pattern import BUILTIN_GAITS

    if name not in BUILTIN_GAITS:
        raise ValueError(f"unknown pattern {name!r}; built-in: {', '.join(BUILTIN_GAITS)}")
    gait = replace(BUILTIN_GAITS[name], **overrides)
    params = {"gait": asdict(gait), "dt": dt, "duration_s": duration_s}
    key = cache_key(name, params, Path(ROBOT_XML).read_bytes(), GENERATOR_VERSION + _generator_source_hash())
    return cache_dir() / f"{name}-{key}.npz"


def builtin_cached(
    name: str,
    kin: Any | None,
    dt: float = 0.005,
    duration_s: float | None = None,
    use_cache: bool = True,
    **overrides: Any,
) -> Pattern:
    """A built-in pattern, from the cache when it was generated before with the
    same parameters and robot model (generation takes seconds). ``kin``: the
    Kinematics to generate with (None: a new one, built only if generating)."""
    from dataclasses import replace

    path = cached_path(name, dt, duration_s, **overrides)
    if use_cache and path.exists():
        try:
            return load_npz(path)
        except Exception:
            pass  # a bad cache entry is regenerated
    from controller.motion.kinematics import Kinematics
    from controller.motion.pattern import BUILTIN_GAITS, generate

    gait = replace(BUILTIN_GAITS[name], **overrides)
    pat = generate(name, gait, kin if kin is not None else Kinematics(), dt=dt, duration_s=duration_s)
    err = lipm_error(pat)
    if err > LIPM_SANITY_M:
        # never play (or cache) a broken pattern; pattern_check has the full checks
        raise RuntimeError(f"generated {name} pattern breaks the LIPM equation by {err * 1000:.0f} mm")
    if use_cache:
        try:
            save_npz(pat, path)
        except OSError:
            pass  # a read-only cache only costs time
    return pat

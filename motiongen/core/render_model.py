"""The G1 as the videos draw it: Menagerie's model with its meshes simplified for drawing.

MuJoCo's offscreen GL here is software (Mesa llvmpipe), and its cost is the triangles: the Menagerie G1 has 393k
mesh faces, rasterised four times a frame (the view, the floor reflection, the shadow map and the shadowed
light pass) at 4x multisampling, for a robot about 200 px tall. `load_g1_render_model()` gives the same model
(same bodies, joints, inertials, materials, lights, floor, sites and statistics) with each mesh reduced by
quadric edge collapse (`fast-simplification`), the faces shared out by surface area (`RENDER_FACES` in all, at
least `MIN_FACES` a mesh), and each new vertex given the normal MuJoCo computed for the nearest original vertex, so
the shading matches; and a 1024-texel shadow map instead of 4096 (`SHADOW_SIZE`: the floor is drawn into the
whole map every frame; the shadow's edge moves by a pixel here and there), drawn without multisampling
(`OFFSCREEN_SAMPLES`: it doubled the cost of a frame; edges are a little more jagged).
eval/results/render_video.json has the speed and the picture difference (no multisampling against the
simplified meshes with it: PSNR 38.7 dB on the robot's panel, 0.8% of its pixels off by more than 16 levels, along
edges; simplified against Menagerie's meshes: about 39 dB, see `previous_round` there), eval/results/render_video.png
a side-by-side view. The compiled model itself is cached too (an MJB file beside the meshes).

Only for pictures: the meshes' collision geoms change with them, so contacts in this model are not the
simulation's (kinematics, camera and lights are the same: the inertials are explicit).

The simplified meshes are computed once (seconds) and kept in a cache file keyed by the source meshes and the
settings (`$MOTIONGEN_CACHE_DIR`, else `$XDG_CACHE_HOME/motiongen`, else `~/.cache/motiongen`), written
atomically; where the cache cannot be written they are computed once per process.
"""
from __future__ import annotations

import hashlib
import os
import zipfile
from functools import lru_cache
from pathlib import Path

import mujoco
import numpy as np

from motiongen.core.io import atomic_path
from motiongen.core import robot
from motiongen.core.robot import load_g1_model, load_g1_spec, menagerie_scene_path

RENDER_FACES = 40_000  # faces of all meshes together after simplification (the source has 393,270)
SHADOW_SIZE = 1024  # shadow map side in texels (the scene's 4096: the floor fills the whole map every frame)
# No multisampling: on llvmpipe 4x MSAA (the scene's; 2 costs the same) doubles the frame, 126 -> 56 ms of CPU at
# 320x240, and changes only the edges (PSNR 39 dB against 4x).
OFFSCREEN_SAMPLES = 0
MIN_FACES = 200  # no mesh below this (small parts keep their outline)
AGGRESSIVENESS = 3.0  # fast-simplification's `agg`: lower keeps the shape closer (7 is its fast default)
_SCHEME = 1  # bump when the way the meshes are made changes, so old cache files are not used


def cache_dir() -> Path:
    if os.environ.get("MOTIONGEN_CACHE_DIR"):
        return Path(os.environ["MOTIONGEN_CACHE_DIR"])
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "motiongen"


def _mesh_arrays(m: mujoco.MjModel, i: int):
    """Mesh i of a compiled model: vertices (in the mesh frame MuJoCo made), faces, per-vertex normals."""
    va, vn = m.mesh_vertadr[i], m.mesh_vertnum[i]
    fa, fn = m.mesh_faceadr[i], m.mesh_facenum[i]
    na, nn = m.mesh_normaladr[i], m.mesh_normalnum[i]
    vert, face = m.mesh_vert[va:va + vn].astype(np.float64), m.mesh_face[fa:fa + fn].astype(np.int64)
    normal, facenormal = m.mesh_normal[na:na + nn], m.mesh_facenormal[fa:fa + fn]
    if nn != vn or not np.array_equal(facenormal, face):  # one normal per vertex, as MuJoCo makes them for STL
        raise ValueError(f"mesh {i}: normals not one per vertex")
    return vert, face, normal


def _simplified(m: mujoco.MjModel) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """(vertices float32, faces int32, normals float32) for every mesh of `m`, simplified."""
    import fast_simplification  # only when the cache has no entry (its import costs little; the work seconds)
    from scipy.spatial import cKDTree

    meshes = [_mesh_arrays(m, i) for i in range(m.nmesh)]
    areas = [0.5 * np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1).sum()
             for v, f, _ in meshes]
    total = float(sum(areas))
    out = []
    for (v0, f0, n0), area in zip(meshes, areas):
        target = max(MIN_FACES, int(RENDER_FACES * area / total))
        if target < len(f0):
            v, f = fast_simplification.simplify(v0, f0, target_count=target, agg=AGGRESSIVENESS)
        else:
            v, f = v0, f0
        _, nearest = cKDTree(v0).query(v)
        out.append((v.astype(np.float32), f.astype(np.int32), n0[nearest].astype(np.float32)))
    return out


def _cache_key(m: mujoco.MjModel) -> str:
    import fast_simplification

    h = hashlib.sha256(f"{_SCHEME} {RENDER_FACES} {MIN_FACES} {AGGRESSIVENESS} "
                       f"{getattr(fast_simplification, '__version__', '?')}".encode())
    for i in range(m.nmesh):
        v, f, n = _mesh_arrays(m, i)
        for a in (v, f, n):
            h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()[:24]


def _load_cached(path: Path, nmesh: int):
    try:
        with np.load(path, allow_pickle=False) as z:
            return [(z[f"v{i}"], z[f"f{i}"], z[f"n{i}"]) for i in range(nmesh)]
    except (OSError, KeyError, ValueError, EOFError, zipfile.BadZipFile):
        return None  # absent, or not ours / cut short: made again


def _save_cached(path: Path, meshes) -> None:
    arrays = {}
    for i, (v, f, n) in enumerate(meshes):
        arrays.update({f"v{i}": v, f"f{i}": f, f"n{i}": n})
    try:
        with atomic_path(path) as tmp:
            np.savez(tmp, **arrays)
    except OSError:
        pass  # a read-only home: the meshes are kept for this process only (lru_cache below)


@lru_cache(maxsize=1)
def _render_meshes():
    m = load_g1_model(sim=False)
    path = cache_dir() / f"g1_render_meshes-{_cache_key(m)}.npz"
    meshes = _load_cached(path, m.nmesh)
    if meshes is None:
        meshes = _simplified(m)
        _save_cached(path, meshes)
    return meshes


def _model_cache_key() -> str:
    """What the compiled render model is made from, without compiling anything: the settings, the MuJoCo and
    fast-simplification versions, the G1 asset files (name, size, modification time) and the code that builds it."""
    import fast_simplification

    h = hashlib.sha256(f"{_SCHEME} {RENDER_FACES} {MIN_FACES} {AGGRESSIVENESS} {SHADOW_SIZE} {OFFSCREEN_SAMPLES} "
                       f"{mujoco.__version__} {getattr(fast_simplification, '__version__', '?')}".encode())
    folder = menagerie_scene_path().parent
    for f in sorted(folder.rglob("*")):
        if f.is_file():
            st = f.stat()
            h.update(f"{f.relative_to(folder)} {st.st_size} {st.st_mtime_ns}\n".encode())
    for source in (robot.__file__, __file__):
        h.update(Path(source).read_bytes())
    return h.hexdigest()[:24]


@lru_cache(maxsize=1)
def _compiled_render_model() -> mujoco.MjModel:
    """The compiled render model, read from its MJB cache file (25 ms) when there is one: building it compiles
    Menagerie's full G1 first (about a second)."""
    path = cache_dir() / f"g1_render_model-{_model_cache_key()}.mjb"
    if path.exists():  # (MuJoCo warns on stderr about a missing file)
        try:
            return mujoco.MjModel.from_binary_path(str(path))
        except (OSError, ValueError, RuntimeError):
            pass  # broken: built again
    model = _build_render_model()
    try:
        with atomic_path(path) as tmp:
            mujoco.mj_saveModel(model, str(tmp), None)
    except OSError:
        pass  # a read-only home: built once per process
    return model


def _build_render_model() -> mujoco.MjModel:
    base = load_g1_model(sim=False)
    spec = load_g1_spec(sim=False)
    for mesh, (v, f, n) in zip(spec.meshes, _render_meshes()):
        mesh.file = ""
        mesh.scale = [1.0, 1.0, 1.0]  # the compiled vertices are scaled already
        mesh.uservert, mesh.userface = v.ravel().tolist(), f.ravel().tolist()
        mesh.usernormal, mesh.userfacenormal = n.ravel().tolist(), f.ravel().tolist()
    # The vertices are in the frame MuJoCo moved each mesh to (its centre and principal axes), so each mesh geom
    # takes the pose the compiled model gave it in that frame.
    mesh_geoms = [i for i in range(base.ngeom) if base.geom_type[i] == mujoco.mjtGeom.mjGEOM_MESH]
    spec_geoms = [g for g in spec.geoms if g.type == mujoco.mjtGeom.mjGEOM_MESH]
    if len(mesh_geoms) != len(spec_geoms) or any(
            base.mesh(base.geom_dataid[i]).name != g.meshname for i, g in zip(mesh_geoms, spec_geoms)):
        raise RuntimeError("G1 spec and model list their mesh geoms differently")
    for i, g in zip(mesh_geoms, spec_geoms):
        g.alt.type = mujoco.mjtOrientation.mjORIENTATION_QUAT
        g.pos, g.quat = base.geom_pos[i].tolist(), base.geom_quat[i].tolist()
    # MuJoCo derives the model's extent and centre from the meshes' bounding boxes, and from the extent the
    # shadow map's frustum and the clipping planes: those of the source model, not of the simplified meshes.
    spec.stat.extent, spec.stat.center = float(base.stat.extent), base.stat.center.tolist()
    spec.stat.meansize, spec.stat.meanmass = float(base.stat.meansize), float(base.stat.meanmass)
    spec.visual.quality.shadowsize = SHADOW_SIZE
    spec.visual.quality.offsamples = OFFSCREEN_SAMPLES
    return spec.compile()


def load_g1_render_model() -> mujoco.MjModel:
    """Menagerie G1 (as `load_g1_model()`) with simplified meshes, for rendering. A fresh copy each call."""
    return _compiled_render_model().__copy__()

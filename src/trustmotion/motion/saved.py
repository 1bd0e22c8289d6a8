"""Motions saved to disk, read back whatever the file: MDM's results.npy, a joints or features .npy, or a BVH
this project wrote."""

from __future__ import annotations

from pathlib import Path

from trustmotion.errors import TrustmotionError


def load_motion(path: str | Path, sample: int = 0) -> tuple[object, str | None, float | None]:
    """(joints or features, prompt or None, fps or None) of motion ``sample`` in a saved file."""
    import numpy as np

    path = Path(path)
    if not path.is_file():
        raise TrustmotionError(f"{path}: no such file")
    suffix = path.suffix.lower()
    if suffix == ".bvh":
        from trustmotion.motion.bvh import read_bvh
        from trustmotion.motion.skeleton import JOINT_NAMES

        motion = read_bvh(path)
        missing = [n for n in JOINT_NAMES if n not in motion.joint_names]
        if missing:
            raise TrustmotionError(f"{path}: not a trustmotion BVH (no joint {missing[0]!r} of the project's "
                                   "22-joint skeleton); other rigs cannot be rendered yet")
        order = [motion.joint_names.index(n) for n in JOINT_NAMES]
        scale = 0.01 if np.abs(motion.offsets).max() > 5 else 1.0  # written in cm or in m
        return motion.positions[:, order] * scale, None, motion.fps
    if suffix != ".npy":
        raise TrustmotionError(f"{path}: expected a .npy or .bvh file")
    if path.name == "results.npy" or _is_pickled(path):
        from trustmotion.motion.results import load_results, results_joints

        res = load_results(path)
        motions = results_joints(res)
        _check_sample(sample, len(motions), path)
        fps = (res.get("metadata") or {}).get("fps") if isinstance(res.get("metadata"), dict) else None
        return motions[sample], res["text"][sample], fps
    try:
        arr = np.load(path, allow_pickle=False)
    except ValueError as exc:
        raise TrustmotionError(f"{path}: not a readable numeric .npy ({exc})") from None
    if arr.ndim == 4:
        _check_sample(sample, arr.shape[0], path)
        arr = arr[sample]
        moving = np.abs(arr).sum(axis=(1, 2)) > 0  # joints.npy pads shorter motions with zero frames
        arr = arr[: int(np.nonzero(moving)[0].max()) + 1] if moving.any() else arr
    elif sample != 0:
        raise TrustmotionError(f"{path}: holds one motion; sample {sample} does not exist")
    return arr, None, None


def motion_count(path: str | Path) -> int:
    """How many motions a saved file holds (``load_motion``'s samples): those of a results.npy or a stacked
    (N, T, 22, 3) joints .npy, else one."""
    import numpy as np

    path = Path(path)
    if not path.is_file():
        raise TrustmotionError(f"{path}: no such file")
    if path.suffix.lower() != ".npy":
        return 1
    if path.name == "results.npy" or _is_pickled(path):
        from trustmotion.motion.results import load_results

        return len(load_results(path)["text"])
    try:
        arr = np.load(path, mmap_mode="r", allow_pickle=False)
    except ValueError as exc:
        raise TrustmotionError(f"{path}: not a readable numeric .npy ({exc})") from None
    return int(arr.shape[0]) if arr.ndim == 4 else 1


def _is_pickled(path: Path) -> bool:
    import numpy as np

    with open(path, "rb") as fh:
        try:
            version = np.lib.format.read_magic(fh)
            header = (np.lib.format.read_array_header_1_0 if version == (1, 0)
                      else np.lib.format.read_array_header_2_0)(fh)
        except ValueError as exc:
            raise TrustmotionError(f"{path}: not a readable .npy file ({exc})") from None
    return header[2] == np.dtype(object)


def _check_sample(sample: int, n: int, path: Path) -> None:
    if not 0 <= sample < n:
        raise TrustmotionError(f"{path}: sample {sample} is out of range (the file holds {n} motions)")

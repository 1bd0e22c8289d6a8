"""MDM's `results.npy`: generated joint motions with their captions, in MDM's exact layout.

The file is `np.save` of a pickled dict:
  motion (N, 22, 3, T) float32 joints, zero-padded after each sample's length;
  text (list of N str); lengths (N,) int64; num_samples (int); num_repetitions (int);
with N = num_samples * num_repetitions in MDM's order: item k is repetition k // num_samples of
sample k % num_samples. MDM's own scripts read it with `np.load(path, allow_pickle=True).item()`.

Unpickling can run arbitrary code, so `load_results` does not use `allow_pickle`: it checks the .npy
header (a 0-d object array) and unpickles with an allow-list of numpy's array/dtype reconstructors only.
"""

from __future__ import annotations

import io
import os
import pickle
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from trustmotion.errors import OutputExistsError, TrustmotionError
from trustmotion.motion.skeleton import NUM_JOINTS

REQUIRED_KEYS = ("motion", "text", "lengths", "num_samples", "num_repetitions")

# What a pickled dict of numpy arrays, lists, str and int needs, under numpy 1.x and 2.x module names.
_ALLOWED_GLOBALS = {
    ("numpy.core.multiarray", "_reconstruct"),
    ("numpy._core.multiarray", "_reconstruct"),
    ("numpy.core.multiarray", "scalar"),
    ("numpy._core.multiarray", "scalar"),
    ("numpy", "ndarray"),
    ("numpy", "dtype"),
    ("_codecs", "encode"),  # how pickle protocol 2 spells bytes; it only encodes a str
}


# -------------------------------------------------------------------------------------------- save
def save_results(
    path: str | os.PathLike,
    joints: Sequence[object] | np.ndarray,
    texts: Sequence[str],
    lengths: Sequence[int] | np.ndarray | None = None,
    num_repetitions: int = 1,
    *,
    overwrite: bool = False,
    metadata: dict | None = None,
) -> Path:
    """Write MDM's `results.npy` from a list of (T_i, 22, 3) arrays or an (N, T, 22, 3) array.

    ``metadata``: an extra ``metadata`` entry of plain values (str, numbers, bools, None, lists, dicts; no
    objects, so the file stays readable without unpickling code); MDM's readers ignore it.

    lengths defaults to each array's frame count (T for a stacked array). A list is zero-padded to
    the longest sample; a stacked array is stored as given (frames past a length are kept, as MDM does).
    """
    out = Path(path)
    if out.suffix != ".npy":
        raise TrustmotionError(f"{out}: results files must end in .npy")
    if out.exists() and not overwrite:
        raise OutputExistsError(out)
    motion, frame_counts = _stack_motion(joints)
    n = motion.shape[0]
    texts = _check_texts(texts, n)
    lengths_arr = _check_lengths(lengths, frame_counts, n)
    reps = int(num_repetitions)
    if reps != num_repetitions or reps < 1 or n % reps:
        raise TrustmotionError(
            f"num_repetitions: must be a positive integer dividing the {n} samples, got {num_repetitions}"
        )
    results = {
        "motion": np.ascontiguousarray(motion.transpose(0, 2, 3, 1)),  # (N, T, 22, 3) -> (N, 22, 3, T)
        "text": texts,
        "lengths": lengths_arr,
        "num_samples": n // reps,
        "num_repetitions": reps,
    }
    if metadata is not None:
        _check_plain(metadata, "metadata")
        results["metadata"] = metadata
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.partial")
    try:
        with open(tmp, "wb") as fh:  # a file object, so np.save does not append another ".npy"
            np.save(fh, np.array(results, dtype=object), allow_pickle=True)
        os.replace(tmp, out)
    finally:
        if tmp.exists():
            tmp.unlink()
    return out


def _check_plain(value: object, where: str) -> None:
    if value is None or isinstance(value, str | bool | int | float):
        return
    if isinstance(value, list | tuple):
        for k, v in enumerate(value):
            _check_plain(v, f"{where}[{k}]")
        return
    if isinstance(value, dict):
        for k, v in value.items():
            if not isinstance(k, str):
                raise TrustmotionError(f"{where}: keys must be strings, got {type(k).__name__}")
            _check_plain(v, f"{where}.{k}")
        return
    raise TrustmotionError(f"{where}: only plain values (str, numbers, lists, dicts) can be stored, "
                           f"got {type(value).__name__}")


def _stack_motion(joints: Sequence[object] | np.ndarray) -> tuple[np.ndarray, list[int]]:
    """(N, T, 22, 3) float32 and each sample's own frame count."""
    if isinstance(joints, np.ndarray) or hasattr(joints, "shape"):
        arr = np.asarray(joints, dtype=np.float32)
        if arr.ndim != 4 or arr.shape[2:] != (NUM_JOINTS, 3) or arr.shape[0] < 1 or arr.shape[1] < 1:
            raise TrustmotionError(f"joints: expected an (N, T, 22, 3) array, got shape {arr.shape}")
        _check_finite(arr, "joints")
        return arr, [arr.shape[1]] * arr.shape[0]
    items = list(joints)
    if not items:
        raise TrustmotionError("joints: no motions given")
    arrays = []
    for i, item in enumerate(items):
        a = np.asarray(item, dtype=np.float32)
        if a.ndim != 3 or a.shape[1:] != (NUM_JOINTS, 3) or a.shape[0] < 1:
            raise TrustmotionError(f"joints[{i}]: expected a (T, 22, 3) array, got shape {a.shape}")
        _check_finite(a, f"joints[{i}]")
        arrays.append(a)
    counts = [len(a) for a in arrays]
    stacked = np.zeros((len(arrays), max(counts), NUM_JOINTS, 3), dtype=np.float32)
    for i, a in enumerate(arrays):
        stacked[i, : len(a)] = a
    return stacked, counts


def _check_finite(arr: np.ndarray, name: str) -> None:
    if not np.isfinite(arr).all():
        raise TrustmotionError(f"{name}: contains NaN or infinite values")


def _check_texts(texts: Sequence[str], n: int) -> list[str]:
    if isinstance(texts, str):
        raise TrustmotionError("texts: expected one caption per motion (a list), got a single string")
    texts = list(texts)
    if len(texts) != n:
        raise TrustmotionError(f"texts: {len(texts)} captions for {n} motions")
    for i, t in enumerate(texts):
        if not isinstance(t, str):
            raise TrustmotionError(f"texts[{i}]: expected a str, got {type(t).__name__}")
    return [str(t) for t in texts]


def _check_lengths(lengths: Sequence[int] | np.ndarray | None, counts: list[int], n: int) -> np.ndarray:
    if lengths is None:
        return np.asarray(counts, dtype=np.int64)
    arr = np.asarray(lengths)
    if arr.shape != (n,):
        raise TrustmotionError(f"lengths: expected {n} lengths, got shape {arr.shape}")
    if not np.issubdtype(arr.dtype, np.integer):
        if not np.issubdtype(arr.dtype, np.floating) or not np.all(arr == np.round(arr)):
            raise TrustmotionError(f"lengths: expected integers, got {arr.dtype}")
    arr = arr.astype(np.int64)
    for i, (length, count) in enumerate(zip(arr, counts, strict=True)):
        if not 1 <= length <= count:
            raise TrustmotionError(f"lengths[{i}]: {length} is outside 1..{count} (the motion's frames)")
    return arr


# -------------------------------------------------------------------------------------------- load
class _RestrictedUnpickler(pickle.Unpickler):
    def find_class(self, module: str, name: str):
        if (module, name) not in _ALLOWED_GLOBALS:
            raise pickle.UnpicklingError(f"global {module}.{name} is not allowed in a results file")
        if module.startswith("numpy.core.") and hasattr(np, "_core"):
            module = "numpy._core." + module[len("numpy.core."):]  # numpy 1.x files under numpy 2
        return super().find_class(module, name)


def load_results(path: str | os.PathLike) -> dict:
    """Read and validate a `results.npy` (MDM's or ours); the dict's arrays are returned as stored."""
    src = Path(path)
    if src.suffix != ".npy":
        raise TrustmotionError(f"{src}: results files end in .npy")
    if not src.is_file():
        raise TrustmotionError(f"{src}: no such file")
    raw = _unpickle_npy_object(src)
    if not isinstance(raw, dict):
        raise TrustmotionError(f"{src}: expected a dict, found {type(raw).__name__}")
    missing = [k for k in REQUIRED_KEYS if k not in raw]
    if missing:
        raise TrustmotionError(f"{src}: not a results file, missing keys {', '.join(missing)}")
    return _validated(raw, src)


def _unpickle_npy_object(src: Path) -> object:
    with open(src, "rb") as fh:
        try:
            version = np.lib.format.read_magic(fh)
            if version == (1, 0):
                shape, _, dtype = np.lib.format.read_array_header_1_0(fh)
            elif version == (2, 0):
                shape, _, dtype = np.lib.format.read_array_header_2_0(fh)
            else:
                raise ValueError(f"unsupported .npy version {version}")
        except ValueError as exc:
            raise TrustmotionError(f"{src}: not a readable .npy file ({exc})") from exc
        if dtype != np.dtype(object) or shape != ():
            raise TrustmotionError(f"{src}: expected a pickled dict, found a {dtype} array of shape {shape}")
        payload = fh.read()
    try:
        array = _RestrictedUnpickler(io.BytesIO(payload), encoding="latin1").load()
    except Exception as exc:  # any malformed or disallowed pickle is a bad file, not a crash
        raise TrustmotionError(f"{src}: cannot read the pickled results ({exc})") from exc
    if not isinstance(array, np.ndarray) or array.shape != ():
        raise TrustmotionError(f"{src}: expected a 0-d object array holding a dict")
    return array.item()


def _validated(raw: dict, src: Path) -> dict:
    motion = raw["motion"]
    if not isinstance(motion, np.ndarray) or motion.ndim != 4 or motion.shape[1:3] != (NUM_JOINTS, 3):
        shape = getattr(motion, "shape", type(motion).__name__)
        raise TrustmotionError(f"{src}: motion must be an (N, 22, 3, T) array, got {shape}")
    if not np.issubdtype(motion.dtype, np.floating):
        raise TrustmotionError(f"{src}: motion must be floating point, got {motion.dtype}")
    n, t_max = motion.shape[0], motion.shape[3]
    text = raw["text"]
    if not isinstance(text, list | tuple) or len(text) != n or not all(isinstance(s, str) for s in text):
        raise TrustmotionError(f"{src}: text must be a list of {n} strings")
    lengths = np.asarray(raw["lengths"])
    if lengths.shape != (n,) or not np.issubdtype(lengths.dtype, np.integer):
        raise TrustmotionError(f"{src}: lengths must be {n} integers, got {lengths.dtype} {lengths.shape}")
    if n and (lengths.min() < 1 or lengths.max() > t_max):
        raise TrustmotionError(f"{src}: lengths must lie in 1..{t_max}")
    try:
        num_samples, reps = int(raw["num_samples"]), int(raw["num_repetitions"])
    except (TypeError, ValueError) as exc:
        raise TrustmotionError(f"{src}: num_samples and num_repetitions must be integers") from exc
    if num_samples * reps != n:
        raise TrustmotionError(f"{src}: num_samples {num_samples} x num_repetitions {reps} != {n} motions")
    return {**raw, "text": list(text), "lengths": lengths, "num_samples": num_samples, "num_repetitions": reps}


def results_joints(results: dict) -> list[np.ndarray]:
    """Each sample as (length_i, 22, 3) joints, in the file's order (repetition-major, as MDM)."""
    motion = results["motion"]
    return [motion[i, :, :, : int(n)].transpose(2, 0, 1) for i, n in enumerate(results["lengths"])]

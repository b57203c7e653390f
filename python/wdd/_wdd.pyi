"""Type stubs of the native module ``wdd._wdd`` (the thin PyO3 layer; use the ``wdd`` API)."""

from os import PathLike
from typing import Iterator, List, Optional, Tuple, Union

import numpy as np
import numpy.typing as npt

__version__: str

class MeshError(ValueError):
    file: Optional[str]
    stage: str
    reason: str

_Path = Union[str, PathLike[str]]
_F64 = npt.NDArray[np.float64]
_I64 = npt.NDArray[np.int64]

def load(path: _Path) -> Tuple[_F64, _I64, str]: ...
def operators(v: _F64, f: _I64, params: str) -> Tuple[_I64, _I64, _F64, _F64, float]: ...
def spectrum(
    path: Optional[str], v: Optional[_F64], f: Optional[_I64], params: str, cache: Optional[str]
) -> Tuple[_F64, _F64, _F64, str]: ...
def curve(
    path: Optional[str], v: Optional[_F64], f: Optional[_I64], params: str, cache: Optional[str]
) -> Tuple[str, str]: ...
def distance(
    x1: _F64, f1: _F64, axis1: str, x2: _F64, f2: _F64, axis2: str, kind: Optional[str], wx: float, wf: float
) -> float: ...
def read_curves(path: _Path) -> Tuple[str, int]: ...
def matrix(
    x: _F64,
    f: _F64,
    labels: List[str],
    axes: List[str],
    params_hashes: List[Optional[str]],
    keys: List[Optional[str]],
    kind: Optional[str],
    wx: float,
    wf: float,
    allow_duplicates: bool,
    filters: List[Optional[str]],
    parts: List[Optional[str]],
    descriptor: Optional[str],
) -> _F64: ...
def evaluate(d: _F64, labels: List[str]) -> str: ...
def parameter_paths() -> List[str]: ...
def resolve_config(params: str) -> Tuple[str, str]: ...

class Ingest:
    def __init__(self, inputs: List[str], params: str, cache: Optional[str]) -> None: ...
    def __iter__(self) -> Iterator[str]: ...
    def __next__(self) -> str: ...
    def summary(self) -> Optional[str]: ...
    def stop(self) -> None: ...

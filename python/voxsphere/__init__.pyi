# Types of the voxsphere package (python/voxsphere/__init__.py has the documentation).
import os
from typing import Any, Mapping, Sequence

import numpy as np
import numpy.typing as npt

__version__: str

ConfigArg = Mapping[str, Any] | str | os.PathLike[str] | None

class Error(Exception): ...
class InvalidInput(Error, ValueError): ...
class ConfigError(Error, ValueError): ...
class TopologyError(Error): ...
class IoError(Error): ...
class NumericalError(Error): ...

class Result:
    id: str
    label: int
    status: str
    reason: str
    failed_stage: str
    method: str
    method_reason: str
    vertices: npt.NDArray[np.float64]
    triangles: npt.NDArray[np.int32]
    sphere: npt.NDArray[np.float64]
    theta: npt.NDArray[np.float64]
    phi: npt.NDArray[np.float64]
    sh_degree: int
    coefficients: npt.NDArray[np.float64]
    normalized_coefficients: npt.NDArray[np.float64]
    descriptor: npt.NDArray[np.float32]
    spacing: tuple[float, float, float]
    origin: tuple[float, float, float]
    direction: npt.NDArray[np.float64]
    metrics: dict[str, Any]
    def __init__(self, fields: Mapping[str, Any]) -> None: ...
    def reconstruct(
        self, degree: int, level: int = 5
    ) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.int32]]: ...

def parameterize(
    mask: npt.ArrayLike,
    spacing: Sequence[float] = (1.0, 1.0, 1.0),
    *,
    label: int | None = None,
    config: ConfigArg = None,
    origin: Sequence[float] | None = None,
    direction: npt.ArrayLike | None = None,
) -> Result: ...
def frame_from_affine(affine: npt.ArrayLike) -> dict[str, Any]: ...
def frame_from_nifti(img: Any) -> dict[str, Any]: ...
def default_config() -> str: ...
def run(
    inputs: str | os.PathLike[str] | Sequence[str | os.PathLike[str]],
    out: str | os.PathLike[str],
    *,
    config: ConfigArg = None,
    threads: int = 0,
    labels: Sequence[int] | None = None,
    binary: bool = False,
    overwrite: bool = False,
) -> dict[str, Any]: ...

class Store:
    path: str
    def __init__(self, path: str | os.PathLike[str]) -> None: ...
    @property
    def config(self) -> str: ...
    @property
    def software_version(self) -> str: ...
    def ids(self) -> list[str]: ...
    def index(self) -> Any: ...  # pandas.DataFrame, or dict[str, np.ndarray] without pandas
    def object(self, id: str) -> Result: ...
    def descriptors(self) -> tuple[list[str], npt.NDArray[np.float32]]: ...
    def query(
        self,
        id_or_mask: str | npt.ArrayLike,
        k: int = 10,
        metric: str = "l2",
        *,
        spacing: Sequence[float] = (1.0, 1.0, 1.0),
        label: int | None = None,
        origin: Sequence[float] | None = None,
        direction: npt.ArrayLike | None = None,
        mirror: bool = False,
        refine: int = 0,
    ) -> list[tuple[str, float]]: ...
    def describe(
        self, id: str, **settings: Any
    ) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float32]]: ...
    def stats(self, group_by: str = "label", level: int | None = None) -> dict[str, dict[str, Any]]: ...

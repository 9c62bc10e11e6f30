"""Type stubs of the Rust extension module (``python/src``); use the API of ``skillfield``."""

from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np
import numpy.typing as npt

DEFAULT_NAMESPACE: str

class MotorField:
    """The motor field every skill of a system shares."""

    @property
    def name(self) -> str:
        """The field's name (e.g. ``joints``)."""
    @property
    def columns(self) -> List[str]:
        """Its columns: the joints, in order."""
    @property
    def shape(self) -> List[int]:
        """Units along each joint."""
    @property
    def units(self) -> int:
        """Units in all (the length of a response)."""
    @property
    def ranges(self) -> List[Tuple[float, float]]:
        """``(lo, hi)`` of each joint (rad): the first and the last unit centre."""
    @property
    def sigma(self) -> float:
        """Tuning width in grid steps."""
    @property
    def hash(self) -> int:
        """The field spec's stable hash (the arbiter refuses a skill whose hash differs)."""
    def centers(self) -> npt.NDArray[np.float64]:
        """The centre of every unit (rad), shape ``(units, joints)``, in row-major order."""
    def to_grid(self, posture: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        """A posture (rad) in grid coordinates (unit steps from the first unit)."""

class Network:
    """A trained skill: a sigma-pi network over population-coded fields."""

    @staticmethod
    def load(path: str) -> "Network":
        """Loads a skill file (from ``skillfield train`` or :meth:`save`)."""
    def save(self, path: str) -> int:
        """Writes the skill file atomically; returns its bytes."""
    @property
    def name(self) -> str:
        """The skill's name (from its spec)."""
    @property
    def motor(self) -> str:
        """The motor field's name."""
    @property
    def samples(self) -> int:
        """Training samples."""
    @property
    def data_hash(self) -> int:
        """Content hash of the training data (columns and values)."""
    @property
    def data_source(self) -> str:
        """Where the training data came from."""
    @property
    def fields(self) -> List[Dict[str, Any]]:
        """The fields: ``name``, ``columns``, ``shape``, ``ranges``, ``sigma``, ``cutoff``, ``hash``."""
    @property
    def nnz(self) -> int:
        """Non-zero weights."""
    def weights(
        self,
    ) -> Tuple[Tuple[int, int], npt.NDArray[np.uint64], npt.NDArray[np.uint32], npt.NDArray[np.float32]]:
        """The weights as compressed sparse rows: ``(shape, indptr, indices, values)``."""
    def query(
        self,
        given: Dict[str, Sequence[float]],
        want: str,
        at_least: Optional[Dict[str, Sequence[float]]] = None,
    ) -> npt.NDArray[np.float32]:
        """Eq. 11: the activation of field ``want`` (in its shape) given the fields' values
        (``at_least``: at or above them)."""

class NativeClient:
    def __init__(self, namespace: str) -> None: ...
    @property
    def namespace(self) -> str: ...
    def status_json(self) -> str: ...
    def skills_json(self) -> str: ...
    def task_fields(self) -> List[str]: ...
    def set_task(self, field: str, values: List[float], relation: str) -> None: ...
    def clear_task(self, field: str) -> None: ...
    def start_skill(
        self,
        path: str,
        name: Optional[str],
        priority: float,
        tasks: List[str],
        climb: bool,
        climb_slope: str,
        restart: Optional[str],
        timeout: float,
    ) -> str: ...
    def stop_skill(self, name: str) -> None: ...
    def skill_names(self) -> List[str]: ...
    def system_file(self) -> Optional[str]: ...
    def reach(
        self,
        target: List[float],
        tasks: List[Tuple[str, float]],
        joints: Optional[List[str]],
        timeout: float,
        tolerance: float,
        settle: float,
        settle_window: float,
    ) -> str: ...

def run_skill(
    skill: Any,
    namespace: str,
    name: str,
    priority: float,
    motor: MotorField,
    task_fields: List[Tuple[str, List[Tuple[float, float]]]],
    rate_hz: float,
) -> int: ...
def motor_field(system: Optional[str] = None, namespace: Optional[str] = None) -> MotorField: ...
def train_array(
    spec_path: str, columns: List[str], values: npt.NDArray[np.float64], source: str
) -> Network: ...
def train_csv(spec_path: str, data_path: str) -> Network: ...
def skillfield_exe() -> str: ...
def remove_if_unused(namespace: str) -> bool: ...

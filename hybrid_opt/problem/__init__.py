"""Problem, robot and task files: read with bounded YAML, validated by strict pydantic specs.

Every mistake in a file becomes a :class:`~hybrid_opt.errors.ProblemFileError` of one line
that names the file and the dotted field. A :class:`Problem` is frozen; lengths in mm,
angles in rad, times in s.
"""

import lazy_loader as _lazy

__getattr__, __dir__, __all__ = _lazy.attach(
    __name__,
    submod_attrs={
        "_problem_argument": ["require_problem"],
        "_fields": ["LIMITS"],
        "_loading": ["load_problem", "load_robot", "problem_from_dict", "robot_from_dict"],
        "_task": ["Task", "load_task", "task_from_dict"],
        "_validated": ["Problem"],
        "_yaml": ["load_yaml_file"],
        "_yaml_bytes": ["read_regular_file"],
    },
)

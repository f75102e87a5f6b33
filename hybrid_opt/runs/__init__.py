"""Runs: the pipeline from a problem to its files (plan, certify, time, write), task runs,
batches of problems (in this process or on Dask), workspace maps, and the verification of
a path or profile CSV before it goes to the machine.
"""

import lazy_loader as _lazy

__getattr__, __dir__, __all__ = _lazy.attach(
    __name__,
    submod_attrs={
        "_batch": ["run_batch"],
        "_pipeline": ["run", "timing_path"],
        "_task_run": ["run_task", "task_profile", "write_task_video", "written_profiles"],
        "_verifier": ["verify"],
        "_verifier_report": ["VerifyCheck", "VerifyFailure", "VerifyReport"],
        "_workspace": ["run_workspace"],
    },
)

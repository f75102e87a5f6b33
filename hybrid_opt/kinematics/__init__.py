"""The robot's kinematics, written once and evaluated by three back-ends.

The split of a pose between hexapod and tripod, the nine leg lengths (mm), the hexapod matrix
H, the tripod Jacobian J_T, the 18 joint angles (rad) and the 18 leg axis distances (mm) are
defined once; numpy evaluates them on batches of poses, CasADi on symbols (the optimal
planner), intervals and interval duals for the proofs; large batches of legs and ratios run
through C generated from the CasADi form (:func:`legs_and_ratios`).
:class:`Robot` is the geometry with its limits; :func:`forward_kinematics` goes back from nine
leg lengths to a pose.
"""

import lazy_loader as _lazy

__getattr__, __dir__, __all__ = _lazy.attach(
    __name__,
    submod_attrs={
        "_argument_types": ["require"],
        "_compiled": [
            "COMPILED_MIN",
            "Kernel",
            "kernel_digest",
            "kernel_for",
            "kernel_function",
            "legs_and_ratios",
            "trig_function",
        ],
        "_elementary": ["DUAL_OPS", "INTERVAL_OPS"],
        "_forward": ["ForwardResult", "forward_kinematics"],
        "_interval_symbolic": ["SYM_INTERVAL_OPS", "SymInterval", "literal", "sym_concatenate"],
        "_intervals": [
            "Dual",
            "Interval",
            "concatenate",
            "hull",
            "intersect_lower",
            "intersect_upper",
        ],
        "_joints": [
            "JOINT_LEGS",
            "JOINT_NAMES",
            "PAIRS",
            "HomeDirections",
            "home_directions",
            "joint_angle_cosines",
            "pair_distance_enclosure",
            "pair_distances_sq",
            "pair_vectors",
            "segment_distance_sq",
            "segment_enclosure_sq",
        ],
        "_loads": ["Body", "Load", "static_leg_forces"],
        "_model": [
            "Geometry",
            "NUMPY_OPS",
            "VECTOR_OPS",
            "det3_columns",
            "det6_laplace",
            "hexapod_leg_vectors",
            "inverse_kinematics",
            "matmul",
            "rot_x",
            "rot_y",
            "split_pose",
            "tripod_leg_vectors",
        ],
        "_numeric": [
            "DELTA_SLACK",
            "as_deltas",
            "as_poses",
            "joint_angles_batch",
            "leg_forces_batch",
            "mat_array",
            "pair_distances_batch",
        ],
        "_robot": ["Robot", "check_inertia", "degenerate_joints"],
        "_rounding": ["check_float_environment", "down", "up"],
        "_symbolic": [
            "dynamic_forces_function",
            "joints_function",
            "leg_derivatives3_function",
            "statics_function",
        ],
    },
)

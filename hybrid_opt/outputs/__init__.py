"""Outputs: summary.json and the CSV files, the output folder staged so that a kill leaves the
old run or the new one, safe folder names, the results table, the figures and the views
(3D animation, report). Plotting libraries are imported only when something is drawn.
"""

import lazy_loader as _lazy

__getattr__, __dir__, __all__ = _lazy.attach(
    __name__,
    submod_attrs={
        "_drawer": ["figure_imports", "start_drawer", "stop_drawer"],
        "_figures": ["plot_results", "plot_task"],
        "_files": [
            "JERK_COLUMNS",
            "FORCE_COLUMNS",
            "PATH_COLUMNS",
            "PROFILE_COLUMNS",
            "SUMMARY_UNITS",
            "UNCERTIFIED_PATH_SUFFIX",
            "UNITS",
            "column_units",
            "csv_header",
            "csv_text",
            "path_columns",
            "is_plan_file",
            "path_file_name",
            "path_table",
            "profile_file_name",
            "read_path_csv",
            "run_files",
            "summary_units",
            "write_path_csv",
            "write_profile_csv",
            "write_summary",
        ],
        "_joint_outputs": [
            "CLEARANCE_COLUMN",
            "JOINT_ANGLE_COLUMN",
            "joint_columns",
            "joint_figures",
            "merge_joint_figures",
        ],
        "_names": ["default_out_dir", "slug"],
        "_out_check": ["check_out"],
        "_notes": ["reason_lines"],
        "_staging": ["hold_lock", "shown", "write_staged"],
        "_table": ["comparison_rows", "comparison_table"],
        "_video": ["VIDEO_FPS", "write_video"],
        "_task_frames": ["task_scene"],
        "_views": ["open_report", "write_task_views", "write_views"],
        "_workspace_figures": ["plot_workspace"],
    },
)

# The problem suite of problems/ and the status each method must reach on it
# (certified | not_certified | failed | infeasible). tests/conftest.py loads it.
nominal_ok.yaml:          {nominal: certified,     greedy: certified,  optimal: certified}
paper.yaml:               {nominal: not_certified, greedy: certified,  optimal: certified}
detour.yaml:              {nominal: not_certified, greedy: certified,  optimal: certified}
greedy_fails.yaml:        {nominal: not_certified, greedy: failed,     optimal: certified}
narrow_goal.yaml:         {nominal: not_certified, greedy: failed,     optimal: certified}
yaw_infeasible.yaml:      {nominal: infeasible,    greedy: infeasible, optimal: infeasible}
start_out_of_stroke.yaml: {nominal: infeasible,    greedy: infeasible, optimal: infeasible}
task_square.yaml:         {nominal: certified,     greedy: certified,  optimal: certified}
payload.yaml:             {nominal: not_certified, greedy: certified,  optimal: certified}
force_infeasible.yaml:    {nominal: infeasible,    greedy: infeasible, optimal: infeasible}
joint_limits.yaml:        {nominal: not_certified, greedy: certified,  optimal: certified}
joint_infeasible.yaml:    {nominal: infeasible,    greedy: infeasible, optimal: infeasible}

"""nbgrader's configuration for an rcm_edu course directory (this folder, or a copy of it: `make grading-course`).

The instructor's source (answers and hidden tests) lives in source/<assignment>/; `nbgrader generate_assignment`
writes the student release to release/<assignment>/, `nbgrader autograde` grades submitted/<student>/<assignment>/
into autograded/ and gradebook.db. Only source/ and this file are the course's to keep: the rest is made from them.
"""

c = get_config()  # noqa: F821 -- nbgrader's config loader defines get_config

c.CourseDirectory.course_id = "rcm_edu"
# What replaces an answer in the release: the same line as `make student` writes, which the checkers of
# rcm_edu.exercises report as "not implemented yet".
c.ClearSolutions.code_stub = {"python": 'raise NotImplementedError("your code here")'}
c.ClearSolutions.text_stub = "YOUR ANSWER HERE"
# A cell may run a checker over a few thousand cases; a hung kernel still fails the cell, not the whole run.
c.ExecutePreprocessor.timeout = 120
# The release keeps no outputs of the instructor's run.
c.ClearOutput.enabled = True

"""nbgrader's configuration for an rcm_edu course directory (``make release`` copies it into $(COURSE) if missing).

The instructor's source (answers and hidden tests) is written from the course notebooks into source/<assignment>/
(``python -m rcm_edu nbgrader-source COURSE``: one assignment per graded notebook, ``01_fk``, ``02_ik``, ...);
`nbgrader generate_assignment` writes the student release to release/<assignment>/, `nbgrader autograde` grades
submitted/<student>/<assignment>/ into autograded/ and gradebook.db. Only this file and the notebooks are the course's
to keep: the rest is made from them.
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

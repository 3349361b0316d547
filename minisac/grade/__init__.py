"""The instructor grader: build, validate and grade the exercise notebooks, safely.

``python -m minisac.grade`` (or ``minisac-grade``) with a verb:

* ``build``: ``solutions/`` -> ``exercises/`` (:func:`minisac.exercises.build_all`);
* ``validate``: every check passes on its solution and fails on its stub, through the grader;
* ``grade SUBMISSIONS_DIR``: graft each student's tagged cells into the release, run them in a
  sandbox, check them from outside, write CSVs and feedback pages;
* ``report``: rewrite the CSVs and pages (after editing the overrides CSV);
* ``show STUDENT``: why a student lost points.

Modules: :mod:`~minisac.grade.release` (what is graded), :mod:`~minisac.grade.submission`
(finding students' cells), :mod:`~minisac.grade.sandbox` and :mod:`~minisac.grade.landlock`
(where student code runs), :mod:`~minisac.grade.wire` and :mod:`~minisac.grade.remote` (how
the checks reach it), :mod:`~minisac.grade.references` (delegation to the reference),
:mod:`~minisac.grade.hidden` (hidden tests), :mod:`~minisac.grade.runner` (grading and the
cache), :mod:`~minisac.grade.report` (CSV and HTML), :mod:`~minisac.grade.validate`.
"""

from minisac.grade.hidden import hidden_test

__all__ = ["hidden_test"]

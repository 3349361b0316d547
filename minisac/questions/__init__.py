"""The course's question bank, as data: one TOML file per notebook or topic.

``areas.toml`` lists the topic areas (with the reference bank's question numbers in each);
every other file holds ``[[question]]`` tables (multiple choice: ``id``, ``area``, ``prompt``,
``options``, ``answer`` (0-based), ``explanations``, one per option) and ``[[explanatory]]``
tables (``id``, ``area``, ``prompt``, ``model_answer``, ``rubric`` as ``[[points, "text"], ...]``).
A file-level ``notebook = "NN"`` says which notebook its questions belong to.

Read it with :func:`minisac.quiz.load_bank`. The notebooks' stored outputs show the questions
they use (notebooks 01, 02, 03 by id, 00b by id, 07 by a seeded draw of two per notebook), so
after editing, adding or removing multiple-choice questions, re-execute the notebooks that show
them (07 whenever a notebook's pool changes) before running strict nbval. ``python -m minisac.questions --out DIR`` releases
the explanatory questions for grading by hand (see that module).
"""

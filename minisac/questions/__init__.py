"""The course's question bank, as data: one TOML file per notebook or topic.

``areas.toml`` lists the topic areas (with the reference bank's question numbers in each);
every other file holds ``[[question]]`` tables (multiple choice: ``id``, ``area``, ``prompt``,
``options``, ``answer`` (0-based), ``explanations``, one per option) and ``[[explanatory]]``
tables (``id``, ``area``, ``prompt``, ``model_answer``, ``rubric`` as ``[[points, "text"], ...]``).
A file-level ``notebook = "NN"`` says which notebook its questions belong to.

Read it with :func:`minisac.quiz.load_bank`. ``python -m minisac.questions --out DIR`` releases
the explanatory questions for grading by hand (see that module).
"""

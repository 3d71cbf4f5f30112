"""Support code of the test suite (not tests themselves; pytest collects only ``test_*.py``).

* :mod:`.blocks` -- small CasADi blocks with closed-form behaviour, exported as FMUs by the
  master's tests, and an SSP writer for them;
* :mod:`.closed_loop` -- closed-loop harnesses rolled out by CasADi (controller tests);
* :mod:`.jacobians` -- central-difference Jacobians for the plant tests;
* :mod:`.imports` -- the package's import graph (AST), its cycles and its third-party imports.
"""

__all__: list[str] = []

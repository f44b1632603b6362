r"""The paper's simulation study, writing into this repository's ``benchmarks/results``.

A thin wrapper of :func:`pkpbo.simulation.experiment.main` (``pkpbo experiment``), whose
``--help`` lists the studies and options. Run from the repository root, e.g.
``python benchmarks/paper_experiment.py --study misleading``; the cache goes to
``./pkpbo-cache`` unless ``--cache`` says otherwise.
"""

from pathlib import Path

from pkpbo.simulation.experiment import main

if __name__ == "__main__":
    main(results=Path(__file__).resolve().parent / "results", prog="python benchmarks/paper_experiment.py")

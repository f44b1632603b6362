r"""The simulation study: setup (:mod:`.setup`), runs incl. the GLISp baseline
(:mod:`.runs`), regret bookkeeping, summaries and figures (:mod:`.report`), and the
study driver (:mod:`.experiment`)."""

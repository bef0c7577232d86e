"""Verification cases of ``shared/VERIFICATION.md`` shared by the tests and the studies:
closed forms (:mod:`.analytic`) and the discrete solves with their errors and stage timings
(:mod:`.problems`)."""

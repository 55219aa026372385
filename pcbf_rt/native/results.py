"""The native step's results, as it writes them after each call (``csrc/pcbf.h``'s ``OUT_*``).

The results sit in the filter's snapshot buffer (:class:`~pcbf_rt.record.RecordSpec`'s
``results``), so the one copy a call makes for its record keeps them too.
"""

(QP_STATUS, ITERATIONS, SOLVES, SOLVE_TIME, GUARD_SCALE, K_OK, SAFE, MARGIN, ROUNDS, MISSED,
 ERR_KIND, ERR_ROW, ERR_VALUE, ERR_FLAG, SHORT_ROW, SHORT_VALUE, COLD_RETRIES, STEP_NS, H,
 FLAG, SIZE) = range(21)
"""FLAG is 1 when the record needs more than the common case's words: a sample or k⁺
outside the safe set, or a row short of its one-step condition."""

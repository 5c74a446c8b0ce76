"""The paper's reproduction: what it runs, its analysis, its claims and its report (``fosmc reproduce``)."""

"""How a study runs: its runs drawn (Monte Carlo) or gridded (sweeps), chunked, executed, stored, summarised."""

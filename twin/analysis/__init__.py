"""The twin analysed: linearised by its own step (rest point, modes, frequency response), the
loops and margins, the baselines' designs on the twin, a simulated FRA, the energy report."""

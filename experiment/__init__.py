"""The simulated experiment above the runtime: scenarios, the rotating-laser simulator, the
four-method comparison of `anglestate simulate`, error maps and figures."""

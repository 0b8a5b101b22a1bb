"""Controller design: tuning against requirements, robustness, the sampled controller and its code."""

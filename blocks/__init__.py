"""blocks: reusable nonlinear I/O blocks (python-control) for IBR control design."""

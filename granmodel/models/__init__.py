"""Models: one package per model, declarations only (equations, boundary conditions, guesses, outputs).

``base`` is the contract every model implements; ``outputs`` the evaluator code they share;
``common`` the pieces they share (logit map of ν, the wall's parameter blocks).  Models register under
the entry-point group ``granmodel.models`` (built-ins: ``isotropic``, ``anisotropic``).
"""

"""bcicore_robot: plants (simulated robots) that bcicore commands drive.

Optional: needs the ``robot`` extra (pymunk, pinocchio). ``bcicore`` never imports it.
"""

__all__: list[str] = []

"""Watch a run in meshcat: live streaming (`LiveViewer`) and an offline HTML replay (`Recorder`).

Both are simulator callbacks, called after every control step k (step 0 included) as

    callback(k, t_k, q, x_d, e1, k_q)          e1 = q - x_d, k_q may be inf (unconstrained)

and both render one frame every 1/fps seconds of *simulated* time; on the other steps they
return after one comparison. The scene, under the meshcat path /meshcat/blf:

- `robot`: the arm at q (Pinocchio's MeshcatVisualizer, the URDF's materials);
- `ghost`: the arm at the reference x_d(t), translucent;
- `readout/<joint>`: per joint a bar of length |e1| / k_q (0 when k_q = inf), green while
  the joint is far from its bound, yellow, then red as the ratio approaches 1.

This package is optional (blf_pin/__init__ does not import it) and never prints: the command
line prints the URL. Pinocchio is reached only through `RobotModel` (model.py).
"""


from .live import LiveViewer
from .replay import Recorder
from .scene import ViewerError, bound_ratio, ratio_colour

__all__ = ["LiveViewer", "Recorder", "ViewerError", "bound_ratio", "ratio_colour"]

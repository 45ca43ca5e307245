"""Column layout of the packed parameter array ``P`` that the numeric kernels read.

``P`` has one row per chain (shape ``(n, NCOL)``, float64); the end-effector mass
travels beside it as a scalar ``me``. Kernels index ``P`` with these constants,
which numba folds in at compile time.

The active angle ``qa`` the kernels take and return is always what the encoder
reads: ``qa_i = theta_i + P[i, OFF]`` with ``theta_i`` the active link's absolute
angle (:func:`rapm.kinematics.chain.link_angle`); with every offset 0 the two agree.
"""

AX = 0  # x of the base joint A_i [m]
AY = 1  # y of the base joint A_i [m]
L1 = 2  # active link length |A_i B_i| [m]
L2 = 3  # passive link length |B_i O| [m]
M1 = 4  # active link mass [kg]
C1 = 5  # active link COM distance from A_i along the link [m]
I1 = 6  # active link inertia about its COM [kg m^2]
JR = 7  # actuator inertia reflected to the active joint [kg m^2]
M2 = 8  # passive link mass [kg]
C2 = 9  # passive link COM distance from B_i along the link [m]
I2 = 10  # passive link inertia about its COM [kg m^2]
FC = 11  # Coulomb friction of the active joint [N m]
FV = 12  # viscous friction of the active joint [N m s/rad]
MODE = 13  # working mode, +1 or -1
FS = 14  # static (breakaway) friction of the active joint [N m]
VS = 15  # Stribeck velocity [rad/s]; 0 = no Stribeck effect (pure Coulomb)
OFF = 16  # encoder zero offset: encoder reading qa_i = link angle theta_i + OFF [rad]
NCOL = 17

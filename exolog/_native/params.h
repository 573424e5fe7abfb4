/* The kernel parameter vector's named positions (exolog/dynamics/params.py):
 * kernels index pv[P_J], never a bare number. Written by hand from params.py;
 * tests/test_native_params.py checks every #define here against it. Other kernels'
 * files may include this header (identical redefinitions are harmless in C). */
#ifndef EXOLOG_PARAMS_H
#define EXOLOG_PARAMS_H

#define P_TS 0
#define P_J 1
#define P_B 2
#define P_FC 3
#define P_TAU0 4
#define P_TAUG 5
#define P_L1 6
#define P_L2 7
#define P_THETA0 8
#define P_K1 9
#define P_K2 10
#define P_KNOM 11
#define P_PSUP 12
#define P_TAUP 13
#define P_DEAD 14
#define P_KM 15
#define P_TAUMAX 16
#define P_MUSCLE_MODEL 17
#define P_BETA 18
#define P_CPR 19
#define P_EPS0 20
#define P_JOINT 21
#define P_R1 22
#define P_R2 23
#define P_N_PARAMS 24

/* The muscle force model's code at pv[P_MUSCLE_MODEL] (params.MUSCLE_MODELS). */
#define P_MUSCLE_LINEAR 0
#define P_MUSCLE_MCKIBBEN 1

/* The joint geometry's code at pv[P_JOINT] (params.JOINT_GEOMETRIES): a lever's muscles
 * pull on the arms pv[P_L1], pv[P_L2], a pulley's over the radii pv[P_R1], pv[P_R2]. */
#define JOINT_LEVER 0
#define JOINT_PULLEY 1

#endif

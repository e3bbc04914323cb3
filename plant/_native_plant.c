/*
 * The PyBullet plant's substep loop in C (see plant/native.py, plant/pybullet_plant.py).
 *
 * Calls the physics of the pybullet extension module itself, through the Bullet client C
 * API that the module exports, on a DIRECT connection of its own. Every command below is
 * the one pybullet's Python function of the same purpose sends (pybullet.c, PyBullet 3.2.x),
 * in the same order, so that this loop and PyBulletPlant's Python loop integrate the same
 * numbers: loadURDF, setGravity, changeDynamics, setCollisionFilterGroupMask,
 * setJointMotorControlArray, setPhysicsEngineParameter, stepSimulation, resetJointState,
 * getJointStates.
 *
 * No Bullet header is shipped with pybullet: the prototypes are declared here from the
 * public API's documented signatures, every handle as an opaque pointer. No struct of the
 * API is read: joint state comes from b3GetStatusActualState's arrays (indexed by the
 * joints' qIndex/uIndex, which Python passes in from pb.getJointInfo), and success is
 * judged from return values that do not depend on the status-code enumeration
 * (b3GetStatusBodyIndex < 0, b3GetStatusActualState == 0, a NULL status).
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#define FX_API __attribute__((visibility("default")))

/* ---- the Bullet client C API (PhysicsClientC_API.h, PhysicsDirectC_API.h) ----------- */
typedef void *b3client;  /* b3PhysicsClientHandle */
typedef void *b3command; /* b3SharedMemoryCommandHandle */
typedef void *b3status;  /* b3SharedMemoryStatusHandle */

b3client b3ConnectPhysicsDirect(void);
void b3DisconnectSharedMemory(b3client client);
int b3CanSubmitCommand(b3client client);
b3status b3SubmitClientCommandAndWaitStatus(b3client client, b3command command);
b3command b3InitSyncBodyInfoCommand(b3client client);

b3command b3LoadUrdfCommandInit(b3client client, const char *file_name);
int b3LoadUrdfCommandSetFlags(b3command command, int flags);
int b3LoadUrdfCommandSetStartPosition(b3command command, double x, double y, double z);
int b3LoadUrdfCommandSetStartOrientation(b3command command, double x, double y, double z,
                                         double w);
int b3LoadUrdfCommandSetUseFixedBase(b3command command, int use_fixed_base);
int b3GetStatusBodyIndex(b3status status);
int b3GetNumJoints(b3client client, int body);

b3command b3InitPhysicsParamCommand(b3client client);
int b3PhysicsParamSetGravity(b3command command, double gx, double gy, double gz);
int b3PhysicsParamSetTimeStep(b3command command, double time_step);
int b3PhysicsParamSetNumSubSteps(b3command command, int num_sub_steps);

b3command b3InitChangeDynamicsInfo(b3client client);
int b3ChangeDynamicsInfoSetLinearDamping(b3command command, int body, double damping);
int b3ChangeDynamicsInfoSetAngularDamping(b3command command, int body, double damping);
int b3ChangeDynamicsInfoSetJointDamping(b3command command, int body, int link, double damping);
int b3ChangeDynamicsInfoSetMaxJointVelocity(b3command command, int body, double velocity);

b3command b3CollisionFilterCommandInit(b3client client);
void b3SetCollisionFilterGroupMask(b3command command, int body, int link, int group, int mask);

b3command b3JointControlCommandInit2(b3client client, int body, int control_mode);
int b3JointControlSetDesiredVelocity(b3command command, int u_index, double value);
int b3JointControlSetKd(b3command command, int u_index, double value);
int b3JointControlSetMaximumForce(b3command command, int u_index, double value);
int b3JointControlSetDesiredForceTorque(b3command command, int u_index, double value);

b3command b3InitStepSimulationCommand(b3client client);

b3command b3RequestActualStateCommandInit(b3client client, int body);
int b3GetStatusActualState(b3status status, int *body, int *num_q, int *num_u,
                           const double **root_local_inertial_frame,
                           const double **actual_q, const double **actual_qdot,
                           const double **joint_reaction_forces);

b3command b3CreatePoseCommandInit(b3client client, int body);
int b3CreatePoseCommandSetJointPosition(b3client client, b3command command, int joint,
                                        double position);
int b3CreatePoseCommandSetJointVelocity(b3client client, b3command command, int joint,
                                        double velocity);

/* ---- our API ------------------------------------------------------------------------ */
/* Bumped whenever a signature below changes: native.py refuses a library of another. */
#define FX_ABI_VERSION 1

enum {
    FX_OK = 0,
    FX_NONFINITE_TORQUE = 1, /* the step was refused; the state is what it was before */
    FX_BAD_ARGUMENT = -1,
    FX_NOT_CONNECTED = -2,
    FX_COMMAND_FAILED = -3, /* no status came back (the server went away) */
    FX_URDF_FAILED = -4,
    FX_JOINT_MISMATCH = -5, /* the URDF loaded with other joints than Python saw */
    FX_STATE_FAILED = -6,   /* the engine did not report the joint state */
    FX_NO_MEMORY = -7,
};

typedef struct fx_plant {
    b3client client;
    int body;
    int n;
    int torque_mode;
    int *joint, *q_index, *u_index;
    double dt_sent; /* the fixedTimeStep last sent; NaN until the first step */
    double *q, *dq; /* the state after the last reset or step */
    double *q_start, *dq_start;
} fx_plant;

FX_API int fx_abi_version(void) { return FX_ABI_VERSION; }

static int submit(fx_plant *p, b3command command)
{
    if (command == NULL)
        return FX_COMMAND_FAILED;
    return b3SubmitClientCommandAndWaitStatus(p->client, command) ? FX_OK : FX_COMMAND_FAILED;
}

static int read_state(fx_plant *p)
{
    int num_q = 0, num_u = 0;
    const double *q = NULL, *qdot = NULL;
    b3command command = b3RequestActualStateCommandInit(p->client, p->body);
    b3status status;
    if (command == NULL)
        return FX_COMMAND_FAILED;
    status = b3SubmitClientCommandAndWaitStatus(p->client, command);
    if (status == NULL)
        return FX_COMMAND_FAILED;
    /* 0 unless the status is CMD_ACTUAL_STATE_UPDATE_COMPLETED: getJointStates' check. */
    if (!b3GetStatusActualState(status, NULL, &num_q, &num_u, NULL, &q, &qdot, NULL) ||
        q == NULL || qdot == NULL)
        return FX_STATE_FAILED;
    for (int i = 0; i < p->n; i++) {
        if (p->q_index[i] >= num_q || p->u_index[i] >= num_u)
            return FX_JOINT_MISMATCH;
        p->q[i] = q[p->q_index[i]];
        p->dq[i] = qdot[p->u_index[i]];
    }
    return FX_OK;
}

/* One resetJointState per joint, as PyBulletPlant.reset does through pybullet. */
static int set_state(fx_plant *p, const double *q0, const double *dq0)
{
    for (int i = 0; i < p->n; i++) {
        b3command command = b3CreatePoseCommandInit(p->client, p->body);
        if (command == NULL)
            return FX_COMMAND_FAILED;
        b3CreatePoseCommandSetJointPosition(p->client, command, p->joint[i], q0[i]);
        b3CreatePoseCommandSetJointVelocity(p->client, command, p->joint[i], dq0[i]);
        int rc = submit(p, command);
        if (rc != FX_OK)
            return rc;
    }
    return read_state(p);
}

FX_API void fx_destroy(fx_plant *p)
{
    if (p == NULL)
        return;
    if (p->client != NULL)
        b3DisconnectSharedMemory(p->client);
    free(p->joint);
    free(p->q_index);
    free(p->u_index);
    free(p->q);
    free(p->dq);
    free(p->q_start);
    free(p->dq_start);
    free(p);
}

/*
 * A DIRECT client holding the arm set up as PyBulletPlant sets it up with every workaround
 * on. joints/q_index/u_index (n each): the revolute joints' indices and their offsets into
 * the engine's q and qdot vectors; n_links: pb.getNumJoints of the body. urdf_flags,
 * velocity_mode, torque_mode: pybullet's constants (URDF_USE_INERTIA_FROM_FILE,
 * VELOCITY_CONTROL, TORQUE_CONTROL), looked up in Python. *err gets an FX_ code.
 */
FX_API fx_plant *fx_create(const char *urdf_path, int urdf_flags, double gx, double gy,
                           double gz, int n, const int *joints, const int *q_index,
                           const int *u_index, int n_links, int velocity_mode,
                           int torque_mode, double max_joint_velocity, int *err)
{
    int dummy, rc = FX_OK;
    if (err == NULL)
        err = &dummy;
    *err = FX_BAD_ARGUMENT;
    if (urdf_path == NULL || joints == NULL || q_index == NULL || u_index == NULL || n < 1 ||
        n_links < n || !isfinite(gx) || !isfinite(gy) || !isfinite(gz) ||
        !(max_joint_velocity > 0.0))
        return NULL;
    for (int i = 0; i < n; i++)
        if (joints[i] < 0 || joints[i] >= n_links || q_index[i] < 0 || u_index[i] < 0)
            return NULL;

    fx_plant *p = calloc(1, sizeof *p);
    if (p == NULL) {
        *err = FX_NO_MEMORY;
        return NULL;
    }
    p->n = n;
    p->torque_mode = torque_mode;
    p->dt_sent = NAN;
    p->joint = malloc(n * sizeof *p->joint);
    p->q_index = malloc(n * sizeof *p->q_index);
    p->u_index = malloc(n * sizeof *p->u_index);
    p->q = calloc(n, sizeof *p->q);
    p->dq = calloc(n, sizeof *p->dq);
    p->q_start = calloc(n, sizeof *p->q_start);
    p->dq_start = calloc(n, sizeof *p->dq_start);
    if (!p->joint || !p->q_index || !p->u_index || !p->q || !p->dq || !p->q_start ||
        !p->dq_start) {
        fx_destroy(p);
        *err = FX_NO_MEMORY;
        return NULL;
    }
    memcpy(p->joint, joints, n * sizeof *joints);
    memcpy(p->q_index, q_index, n * sizeof *q_index);
    memcpy(p->u_index, u_index, n * sizeof *u_index);

    p->client = b3ConnectPhysicsDirect();
    if (p->client == NULL || !b3CanSubmitCommand(p->client)) {
        fx_destroy(p);
        *err = FX_NOT_CONNECTED;
        return NULL;
    }
    /* pb.connect syncs body info right after connecting; a fresh server has none. */
    if ((rc = submit(p, b3InitSyncBodyInfoCommand(p->client))) != FX_OK)
        goto fail;

    {
        b3command command = b3LoadUrdfCommandInit(p->client, urdf_path);
        b3status status;
        if (command == NULL) {
            rc = FX_COMMAND_FAILED;
            goto fail;
        }
        b3LoadUrdfCommandSetFlags(command, urdf_flags);
        b3LoadUrdfCommandSetStartPosition(command, 0.0, 0.0, 0.0);
        b3LoadUrdfCommandSetStartOrientation(command, 0.0, 0.0, 0.0, 1.0);
        b3LoadUrdfCommandSetUseFixedBase(command, 1);
        status = b3SubmitClientCommandAndWaitStatus(p->client, command);
        p->body = status ? b3GetStatusBodyIndex(status) : -1;
        if (p->body < 0) {
            rc = FX_URDF_FAILED;
            goto fail;
        }
    }
    if (b3GetNumJoints(p->client, p->body) != n_links) {
        rc = FX_JOINT_MISMATCH;
        goto fail;
    }

    {
        b3command command = b3InitPhysicsParamCommand(p->client);
        if (command == NULL) {
            rc = FX_COMMAND_FAILED;
            goto fail;
        }
        b3PhysicsParamSetGravity(command, gx, gy, gz);
        if ((rc = submit(p, command)) != FX_OK)
            goto fail;
    }

    for (int link = -1; link < n_links; link++) {
        /* changeDynamics(linearDamping=0, angularDamping=0, jointDamping=0) is one command;
         * the joint damping setter comes last so the command keeps this link's index
         * (the two body-wide setters write link -1 into it). */
        b3command command = b3InitChangeDynamicsInfo(p->client);
        if (command == NULL) {
            rc = FX_COMMAND_FAILED;
            goto fail;
        }
        b3ChangeDynamicsInfoSetLinearDamping(command, p->body, 0.0);
        b3ChangeDynamicsInfoSetAngularDamping(command, p->body, 0.0);
        b3ChangeDynamicsInfoSetJointDamping(command, p->body, link, 0.0);
        if ((rc = submit(p, command)) != FX_OK)
            goto fail;

        command = b3InitChangeDynamicsInfo(p->client);
        if (command == NULL) {
            rc = FX_COMMAND_FAILED;
            goto fail;
        }
        b3ChangeDynamicsInfoSetMaxJointVelocity(command, p->body, max_joint_velocity);
        if ((rc = submit(p, command)) != FX_OK)
            goto fail;

        command = b3CollisionFilterCommandInit(p->client);
        if (command == NULL) {
            rc = FX_COMMAND_FAILED;
            goto fail;
        }
        b3SetCollisionFilterGroupMask(command, p->body, link, 0, 0);
        if ((rc = submit(p, command)) != FX_OK)
            goto fail;
    }

    {
        /* setJointMotorControlArray(VELOCITY_CONTROL, forces=0): pybullet also sends its
         * defaults for the arguments not given, target velocity 0 and velocity gain 1. */
        b3command command = b3JointControlCommandInit2(p->client, p->body, velocity_mode);
        if (command == NULL) {
            rc = FX_COMMAND_FAILED;
            goto fail;
        }
        for (int i = 0; i < n; i++) {
            b3JointControlSetDesiredVelocity(command, p->u_index[i], 0.0);
            b3JointControlSetKd(command, p->u_index[i], 1.0);
            b3JointControlSetMaximumForce(command, p->u_index[i], 0.0);
        }
        if ((rc = submit(p, command)) != FX_OK)
            goto fail;
    }

    if ((rc = read_state(p)) != FX_OK)
        goto fail;
    *err = FX_OK;
    return p;

fail:
    fx_destroy(p);
    *err = rc;
    return NULL;
}

FX_API int fx_reset(fx_plant *p, const double *q0, const double *dq0)
{
    if (p == NULL || q0 == NULL || dq0 == NULL)
        return FX_BAD_ARGUMENT;
    for (int i = 0; i < p->n; i++)
        if (!isfinite(q0[i]) || !isfinite(dq0[i]))
            return FX_BAD_ARGUMENT;
    if (!b3CanSubmitCommand(p->client))
        return FX_NOT_CONNECTED;
    return set_state(p, q0, dq0);
}

FX_API int fx_get_state(const fx_plant *p, double *q, double *dq)
{
    if (p == NULL || q == NULL || dq == NULL)
        return FX_BAD_ARGUMENT;
    memcpy(q, p->q, p->n * sizeof *q);
    memcpy(dq, p->dq, p->n * sizeof *dq);
    return FX_OK;
}

/*
 * Hold tau (n) for h seconds over `substeps` internal steps of h/substeps, the disturbance
 * evaluated at every internal step k with that step's state:
 *     d_i = scale*(coulomb_i sign(dq_i) + (viscous_i + modulated_i sin(omega t_k + phase)) dq_i
 *                  + cubic_i q_i^3),   sign(0) = 0,   t_k = t0 + k (h/substeps)
 *     tau_k = tau - d
 * in PaperDisturbance.values' order of operations (compiled without FMA contraction),
 * so the result is PyBulletPlant's Python loop's to the bit. coulomb == NULL: no
 * disturbance, tau_k = tau.
 *
 * Outputs: q_out, dq_out (n) the state after the step; tau_applied_out (substeps x n,
 * row-major) the torque of every internal step; q_hist, dq_hist (substeps x n, may be
 * NULL) the state at the start of every internal step.
 * A non-finite tau_k refuses the step: FX_NONFINITE_TORQUE, *bad_substep = k, row k of
 * tau_applied_out holds it, and the engine is put back to the state before the step.
 */
FX_API int fx_step(fx_plant *p, const double *tau, double t0, double h, int substeps,
                   const double *coulomb, const double *viscous, const double *modulated,
                   const double *cubic, double omega, double phase, double scale,
                   double *q_out, double *dq_out, double *tau_applied_out, double *q_hist,
                   double *dq_hist, int *bad_substep)
{
    if (p == NULL || tau == NULL || q_out == NULL || dq_out == NULL ||
        tau_applied_out == NULL || substeps < 1 || !isfinite(t0) || !(h > 0.0) ||
        !isfinite(h) || (q_hist == NULL) != (dq_hist == NULL))
        return FX_BAD_ARGUMENT;
    if (coulomb != NULL && (viscous == NULL || modulated == NULL || cubic == NULL ||
                            !isfinite(omega) || !isfinite(phase) || !isfinite(scale)))
        return FX_BAD_ARGUMENT;
    if (!b3CanSubmitCommand(p->client))
        return FX_NOT_CONNECTED;
    const int n = p->n;
    const double dt = h / substeps;
    int rc;

    if (!(dt == p->dt_sent)) {
        /* setPhysicsEngineParameter(fixedTimeStep=dt, numSubSteps=0) */
        b3command command = b3InitPhysicsParamCommand(p->client);
        if (command == NULL)
            return FX_COMMAND_FAILED;
        b3PhysicsParamSetNumSubSteps(command, 0);
        b3PhysicsParamSetTimeStep(command, dt);
        if ((rc = submit(p, command)) != FX_OK)
            return rc;
        p->dt_sent = dt;
    }
    memcpy(p->q_start, p->q, n * sizeof *p->q);
    memcpy(p->dq_start, p->dq, n * sizeof *p->dq);

    for (int k = 0; k < substeps; k++) {
        const double t_k = t0 + k * dt;
        double *tau_k = tau_applied_out + (size_t)k * n;
        int finite = 1;
        if (q_hist != NULL) {
            memcpy(q_hist + (size_t)k * n, p->q, n * sizeof *p->q);
            memcpy(dq_hist + (size_t)k * n, p->dq, n * sizeof *p->dq);
        }
        if (coulomb == NULL) {
            for (int i = 0; i < n; i++)
                tau_k[i] = tau[i];
        } else {
            const double s = sin(omega * t_k + phase);
            for (int i = 0; i < n; i++) {
                const double v = p->dq[i], qi = p->q[i];
                const double sgn = v > 0.0 ? 1.0 : (v < 0.0 ? -1.0 : 0.0);
                const double d = scale * (coulomb[i] * sgn + (viscous[i] + modulated[i] * s) * v +
                                          cubic[i] * qi * qi * qi);
                tau_k[i] = tau[i] - d;
            }
        }
        for (int i = 0; i < n; i++)
            finite &= isfinite(tau_k[i]) != 0;
        if (!finite) {
            if (bad_substep != NULL)
                *bad_substep = k;
            if (k > 0 && (rc = set_state(p, p->q_start, p->dq_start)) != FX_OK)
                return rc;
            return FX_NONFINITE_TORQUE;
        }

        /* TORQUE_CONTROL lasts one engine step: sent before every one. */
        b3command command = b3JointControlCommandInit2(p->client, p->body, p->torque_mode);
        if (command == NULL)
            return FX_COMMAND_FAILED;
        for (int i = 0; i < n; i++)
            b3JointControlSetDesiredForceTorque(command, p->u_index[i], tau_k[i]);
        if ((rc = submit(p, command)) != FX_OK)
            return rc;
        if ((rc = submit(p, b3InitStepSimulationCommand(p->client))) != FX_OK)
            return rc;
        if ((rc = read_state(p)) != FX_OK)
            return rc;
    }
    memcpy(q_out, p->q, n * sizeof *q_out);
    memcpy(dq_out, p->dq, n * sizeof *dq_out);
    return FX_OK;
}

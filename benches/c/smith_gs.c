/*
 * smith_gs.c: Smith's coupled heart (the `smith` model, docs/models/smith.md)
 * written out by hand in plain C, as the speed baseline for HaemoLab's
 * coupled-model stepper (benches/smith.rs prints ours against it).
 *
 * The circuit is `assets/models/smith.json`, in its own clinical units
 * (ml, mmHg, s), with its parameters copied here:
 *
 *   vena cava -> tricuspid -> RV -> pulmonary valve -> pulmonary artery
 *   -> pulmonary resistance -> pulmonary veins -> mitral -> LV
 *   -> aortic valve -> aorta -> systemic resistance -> vena cava
 *
 * - the four valves are inertial and ideal: while open
 *   Q <- Q + dt (dP - R Q) / L, shut when Q would reach 0, open again
 *   (Q = dt dP / L) when dP > 0;
 * - the ventricles' free walls are P = e Ees (V - Vd) + (1 - e) P0 (exp(l (V - V0)) - 1),
 *   and share a septum of the same law whose volume V_spt solves
 *   P_spt(V_spt) - P_lvf(V_lv - V_spt) + P_rvf(V_rv + V_spt) = 0 (Newton from
 *   a first-order prediction of the last root: one residual evaluation a
 *   step, with the last correction applied to the linearised free-wall
 *   pressures);
 * - the pericardium adds P0 (exp(l (V_lv + V_rv - V0)) - 1) + P_thorax to both
 *   ventricles; the thoracic pressure (-4 mmHg) acts on the pulmonary artery
 *   and veins;
 * - the activation is e(t) = exp(-80 (t_b - 0.27)^2) at 80 bpm.
 *
 * The scheme is the Gauss-Seidel-like explicit step HaemoLab's default scheme
 * takes: volumes from the previous step's flows, pressures from the new
 * volumes, flows from the new pressures. Written as a careful C programmer
 * would on a first try, with the septum solved as the model says: that is what
 * it is a baseline for.
 *
 *   gcc -O3 -march=native -o smith_gs benches/c/smith_gs.c -lm
 *   ./smith_gs DT BEATS        (defaults 1e-4 s and 1000 beats)
 *
 * Prints one JSON line: the wall time per step in ns, the number of steps,
 * the last beat's LV stroke volume, end-diastolic and end-systolic volumes
 * (the LV's largest and smallest volume), aortic max/min/mean pressure (ml,
 * mmHg), the septum's mean volume and Newton evaluations per step, and the
 * total volume (ml), to set beside `haemolab simulate --model smith`.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

enum { LV, AO, VC, RV, PA, PU, N_COMPARTMENTS };

static double seconds_now(void) {
    struct timespec now;
    clock_gettime(CLOCK_MONOTONIC, &now);
    return (double)now.tv_sec + 1e-9 * (double)now.tv_nsec;
}

/* An elastance wall: ESPVR slope and intercept, exponential EDPVR. */
struct wall {
    double ees, vd, p0, lambda, v0;
};

/* P, dP/dV and dP/de of a wall at volume v and activation e. */
static void wall_eval(const struct wall *w, double v, double e, double *p, double *dp_dv, double *dp_de) {
    const double active = w->ees * (v - w->vd);
    if (e >= 1.0) {
        *p = active;
        *dp_dv = w->ees;
        *dp_de = active;
        return;
    }
    const double x = w->p0 * exp(w->lambda * (v - w->v0));
    *p = e * active + (1.0 - e) * (x - w->p0);
    *dp_dv = e * w->ees + (1.0 - e) * w->lambda * x;
    *dp_de = active - (x - w->p0);
}

/* An ideal inertial valve's new flow from the pressure drop. */
static double valve_step(double q, int *open, double drop, double r, double inv_l, double dt) {
    if (*open) {
        const double next = q + dt * ((drop - r * q) * inv_l);
        if (next <= 0.0) {
            *open = 0;
            return 0.0;
        }
        return next;
    }
    if (drop > 0.0) {
        *open = 1;
        return dt * drop * inv_l;
    }
    return 0.0;
}

int main(int argc, char **argv) {
    const double dt = argc > 1 ? atof(argv[1]) : 1e-4;
    const long beats = argc > 2 ? atol(argv[2]) : 1000;
    const double period = 60.0 / 80.0;

    /* assets/models/smith.json (ml, mmHg, s). */
    const struct wall lv = {2.827740357930424, 0.0, 0.0680307826165224, 0.033, 0.0};
    const struct wall rv = {0.6585559772580669, 0.0, 0.1552631973717766, 0.023, 0.0};
    const struct wall spt = {48.75414410224869, 2.0, 1.1100943580204317, 0.435, 2.0};
    const double pcd_p0 = 0.5002925248646135, pcd_lambda = 0.03, pcd_v0 = 200.0;
    const double p_thorax = -4.0;
    const double e_ao = 1.0 / 1.3604285714285713, e_vc = 1.0 / 103.35038759689922;
    const double e_pa = 1.0 / 2.996, e_pu = 1.0 / 156.84941176470588;
    const double r_tv = 0.024752103928833948, il_tv = 1.0 / 9.750828820449738e-05;
    const double r_pv = 0.007500637554192106, il_pv = 1.0 / 0.00015001275108384213;
    const double r_mv = 0.017476485501267607, il_mv = 1.0 / 9.750828820449738e-05;
    const double r_av = 0.03997839816384393, il_av = 1.0 / 0.00037503187770960525;
    const double g_pul = 1.0 / 0.14476230479590765, g_sys = 1.0 / 1.047089002565218;

    /* 1500 ml, spread roughly as at rest (the periodic state does not depend on it). */
    double volume[N_COMPARTMENTS];
    volume[LV] = 100;
    volume[AO] = 140;
    volume[VC] = 900;
    volume[RV] = 90;
    volume[PA] = 50;
    volume[PU] = 220;

    const long steps_per_beat = (long)llround(period / dt);
    const long steps = steps_per_beat * beats;

    double q_tv = 0, q_pv = 0, q_pul = 0, q_mv = 0, q_av = 0, q_sys = 0;
    int open_tv = 0, open_pv = 0, open_mv = 0, open_av = 0;

    /* The septum's last root, its inputs and sensitivities (the prediction). */
    double x_last = spt.vd, vl_last = NAN, vr_last = NAN, e_last = NAN;
    double s_vl = 0, s_vr = 0, s_e = 0;
    long evaluations = 0;

    /* Statistics of the last beat. */
    double lv_v_max = -1e9, lv_v_min = 1e9, ao_p_max = -1e9, ao_p_min = 1e9, ao_p_sum = 0, spt_sum = 0;
    long last_beat_samples = 0;

    const double start = seconds_now();
    for (long step = 0; step < steps; step++) {
        const double t_beat = (double)((step + 1) % steps_per_beat) * dt;
        const double d = t_beat - 0.27;
        const double e = exp(-80.0 * d * d);

        /* 1. Volumes from the previous step's flows. */
        volume[LV] += dt * (q_mv - q_av);
        volume[AO] += dt * (q_av - q_sys);
        volume[VC] += dt * (q_sys - q_tv);
        volume[RV] += dt * (q_tv - q_pv);
        volume[PA] += dt * (q_pv - q_pul);
        volume[PU] += dt * (q_pul - q_mv);

        /* 2. Pressures from the new volumes: vessels, septum, pericardium, thorax. */
        const double p_ao = e_ao * volume[AO];
        const double p_vc = e_vc * volume[VC];
        const double p_pa = e_pa * volume[PA] + p_thorax;
        const double p_pu = e_pu * volume[PU] + p_thorax;
        const double vl = volume[LV], vr = volume[RV];
        double x = x_last;
        if (vl_last == vl_last) { /* not NaN: predict from the last root */
            const double guess = x_last + s_vl * (vl - vl_last) + s_vr * (vr - vr_last) + s_e * (e - e_last);
            if (isfinite(guess)) x = guess;
        }
        double p_lvf = 0, p_rvf = 0;
        for (int iteration = 0; iteration < 200; iteration++) {
            double ps, es, ps_e, pl, el, pl_e, pr, er, pr_e;
            wall_eval(&spt, x, e, &ps, &es, &ps_e);
            wall_eval(&lv, vl - x, e, &pl, &el, &pl_e);
            wall_eval(&rv, vr + x, e, &pr, &er, &pr_e);
            evaluations++;
            const double r = ps - pl + pr, inv = 1.0 / (es + el + er);
            const double dx = -r * inv;
            s_vl = el * inv;
            s_vr = -er * inv;
            s_e = -(ps_e - pl_e + pr_e) * inv;
            if (fabs(dx) <= 1e-5 || r == 0.0) {
                /* The last correction, with the free-wall pressures linearised. */
                x += dx;
                p_lvf = pl - el * dx;
                p_rvf = pr + er * dx;
                break;
            }
            x += dx;
        }
        x_last = x;
        vl_last = vl;
        vr_last = vr;
        e_last = e;
        const double p_peri = pcd_p0 * (exp(pcd_lambda * (vl + vr - pcd_v0)) - 1.0) + p_thorax;
        const double p_lv = p_lvf + p_peri;
        const double p_rv = p_rvf + p_peri;

        /* 3. Flows from the new pressures. */
        q_tv = valve_step(q_tv, &open_tv, p_vc - p_rv, r_tv, il_tv, dt);
        q_pv = valve_step(q_pv, &open_pv, p_rv - p_pa, r_pv, il_pv, dt);
        q_pul = g_pul * (p_pa - p_pu);
        q_mv = valve_step(q_mv, &open_mv, p_pu - p_lv, r_mv, il_mv, dt);
        q_av = valve_step(q_av, &open_av, p_lv - p_ao, r_av, il_av, dt);
        q_sys = g_sys * (p_ao - p_vc);

        if (step >= steps - steps_per_beat) {
            if (volume[LV] > lv_v_max) lv_v_max = volume[LV];
            if (volume[LV] < lv_v_min) lv_v_min = volume[LV];
            if (p_ao > ao_p_max) ao_p_max = p_ao;
            if (p_ao < ao_p_min) ao_p_min = p_ao;
            ao_p_sum += p_ao;
            spt_sum += x;
            last_beat_samples++;
        }
    }
    const double elapsed = seconds_now() - start;

    double total_volume = 0;
    for (int k = 0; k < N_COMPARTMENTS; k++) total_volume += volume[k];

    printf("{\"ns_per_step\": %.3f, \"steps\": %ld, \"sv_ml\": %.4f, \"edv_ml\": %.4f, "
           "\"esv_ml\": %.4f, \"ao_p_max_mmhg\": %.4f, \"ao_p_min_mmhg\": %.4f, "
           "\"ao_p_mean_mmhg\": %.4f, \"septum_mean_ml\": %.4f, \"evaluations_per_step\": %.4f, "
           "\"total_volume_ml\": %.9f}\n",
           elapsed / (double)steps * 1e9, steps, lv_v_max - lv_v_min, lv_v_max, lv_v_min, ao_p_max, ao_p_min,
           ao_p_sum / (double)last_beat_samples, spt_sum / (double)last_beat_samples,
           (double)evaluations / (double)steps, total_volume);
    return 0;
}

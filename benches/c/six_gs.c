/*
 * six_gs.c: the six-compartment model written out by hand in plain C, as the
 * speed baseline for HaemoLab's stepper (benches/step.rs, .ci/bench and the
 * e2e check "benchmark(100) on six vs native C").
 *
 * The circuit is the thesis's six-compartment loop (docs/models/six.md):
 *
 *   vena cava -> tricuspid -> RV -> pulmonary valve -> pulmonary artery
 *   -> pulmonary resistance -> pulmonary veins -> mitral -> LV
 *   -> aortic valve -> aorta -> systemic resistance -> vena cava
 *
 * in SI units (Pa, m^3, s), with every unstressed volume 0, ideal valves
 * (Q = dP/R when open, 0 when shut) and a Gaussian activation
 * e(t) = exp(-80 (t_b - 0.27)^2) at 80 bpm driving both ventricles:
 * P = (e Ees + (1 - e) Eed) V.
 *
 * The scheme is the thesis's "Gauss-Seidel like" explicit step, the same
 * one HaemoLab's default scheme takes: the volumes advance with the flows of
 * the previous step, the pressures follow from the new volumes, and the new
 * flows from the new pressures. No tricks beyond what a careful C programmer
 * writes on a first try: that is what it is a baseline for.
 *
 *   gcc -O2 -o six_gs benches/c/six_gs.c -lm
 *   ./six_gs DT BEATS        (defaults 1e-4 s and 1000 beats)
 *
 * Prints one JSON line: the wall time per step in ns, the number of steps, and
 * the last beat's LV stroke volume, end-diastolic and end-systolic volumes,
 * aortic max/min/mean pressure (ml, mmHg) and the total volume (ml), so the
 * numbers can be set beside `haemolab simulate --model six`.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

/* SI per clinical unit. */
#define PA_PER_MMHG 133.322
#define M3_PER_ML 1e-6

enum { LV, AO, VC, RV, PA, PU, N_COMPARTMENTS };

static double seconds_now(void) {
    struct timespec now;
    clock_gettime(CLOCK_MONOTONIC, &now);
    return (double)now.tv_sec + 1e-9 * (double)now.tv_nsec;
}

/* Flow through an ideal valve: forward only. */
static double valve_flow(double p_up, double p_down, double resistance) {
    return p_up > p_down ? (p_up - p_down) / resistance : 0.0;
}

int main(int argc, char **argv) {
    const double dt = argc > 1 ? atof(argv[1]) : 1e-4;
    const long beats = argc > 2 ? atol(argv[2]) : 1000;
    const double period = 60.0 / 80.0;

    /* Thesis Table 5.1 (SI: Pa/m^3, Pa s/m^3). */
    const double lv_ees = 100e6, lv_eed = 0.33e6;
    const double rv_ees = 54e6, rv_eed = 0.23e6;
    const double e_ao = 98e6, e_vc = 1.3e6, e_pa = 72e6, e_pu = 1.9e6;
    const double r_aortic = 2.75e6, r_systemic = 170e6, r_tricuspid = 1e6;
    const double r_pulmonary_valve = 1e6, r_pulmonary = 9.4e6, r_mitral = 6.1e6;

    /* 1500 ml of stressed volume, spread roughly as at rest. */
    double volume[N_COMPARTMENTS];
    volume[LV] = 120 * M3_PER_ML;
    volume[AO] = 60 * M3_PER_ML;
    volume[VC] = 1000 * M3_PER_ML;
    volume[RV] = 100 * M3_PER_ML;
    volume[PA] = 20 * M3_PER_ML;
    volume[PU] = 200 * M3_PER_ML;

    const long steps_per_beat = (long)llround(period / dt);
    const long steps = steps_per_beat * beats;

    double q_tricuspid = 0, q_pulmonary_valve = 0, q_pulmonary = 0;
    double q_mitral = 0, q_aortic = 0, q_systemic = 0;

    /* Statistics of the last beat. */
    double lv_v_max = -1e9, lv_v_min = 1e9, ao_p_max = -1e9, ao_p_min = 1e9, ao_p_sum = 0;
    long last_beat_samples = 0;

    const double start = seconds_now();
    for (long step = 0; step < steps; step++) {
        const double t = (double)(step + 1) * dt;
        const double t_beat = fmod(t, period);
        const double activation = exp(-80.0 * (t_beat - 0.27) * (t_beat - 0.27));

        /* 1. Volumes from the previous step's flows. */
        volume[LV] += dt * (q_mitral - q_aortic);
        volume[AO] += dt * (q_aortic - q_systemic);
        volume[VC] += dt * (q_systemic - q_tricuspid);
        volume[RV] += dt * (q_tricuspid - q_pulmonary_valve);
        volume[PA] += dt * (q_pulmonary_valve - q_pulmonary);
        volume[PU] += dt * (q_pulmonary - q_mitral);

        /* 2. Pressures from the new volumes. */
        const double p_lv = (activation * lv_ees + (1 - activation) * lv_eed) * volume[LV];
        const double p_ao = e_ao * volume[AO];
        const double p_vc = e_vc * volume[VC];
        const double p_rv = (activation * rv_ees + (1 - activation) * rv_eed) * volume[RV];
        const double p_pa = e_pa * volume[PA];
        const double p_pu = e_pu * volume[PU];

        /* 3. Flows from the new pressures. */
        q_tricuspid = valve_flow(p_vc, p_rv, r_tricuspid);
        q_pulmonary_valve = valve_flow(p_rv, p_pa, r_pulmonary_valve);
        q_pulmonary = (p_pa - p_pu) / r_pulmonary;
        q_mitral = valve_flow(p_pu, p_lv, r_mitral);
        q_aortic = valve_flow(p_lv, p_ao, r_aortic);
        q_systemic = (p_ao - p_vc) / r_systemic;

        if (step >= steps - steps_per_beat) {
            if (volume[LV] > lv_v_max) lv_v_max = volume[LV];
            if (volume[LV] < lv_v_min) lv_v_min = volume[LV];
            if (p_ao > ao_p_max) ao_p_max = p_ao;
            if (p_ao < ao_p_min) ao_p_min = p_ao;
            ao_p_sum += p_ao;
            last_beat_samples++;
        }
    }
    const double elapsed = seconds_now() - start;

    double total_volume = 0;
    for (int k = 0; k < N_COMPARTMENTS; k++) total_volume += volume[k];

    printf("{\"ns_per_step\": %.3f, \"steps\": %ld, \"sv_ml\": %.4f, \"edv_ml\": %.4f, "
           "\"esv_ml\": %.4f, \"ao_p_max_mmhg\": %.4f, \"ao_p_min_mmhg\": %.4f, "
           "\"ao_p_mean_mmhg\": %.4f, \"total_volume_ml\": %.9f}\n",
           elapsed / (double)steps * 1e9, steps, (lv_v_max - lv_v_min) / M3_PER_ML,
           lv_v_max / M3_PER_ML, lv_v_min / M3_PER_ML, ao_p_max / PA_PER_MMHG,
           ao_p_min / PA_PER_MMHG, ao_p_sum / (double)last_beat_samples / PA_PER_MMHG,
           total_volume / M3_PER_ML);
    return 0;
}

"""Shared by the example scripts: run the PI design and the classical one on a compiled plant
under the same disturbances and print the numbers side by side."""

import pi_robust as pr


def compare(plant, poles, bandwidth, reference, disturbance, *, t_final=3.0, settling_time=1.5, dt=1e-4):
    rows = {}
    for observer in ("pi", "luenberger"):
        ctrl = pr.IoLinearizingController(plant, poles, observer=observer, observer_bandwidth=bandwidth,
                                          reference=reference)
        res = pr.simulate(plant, ctrl, t_final=t_final, dt=dt, disturbance=disturbance, record_every=10)
        rows[observer] = res.metrics(settling_time=settling_time)
    names = plant.output_names
    print(f"{plant.system.name}: max |y - y_ref| after {settling_time} s")
    print(f"  {'output':10s} {'PI-observer':>14s} {'classical':>14s}")
    for i, name in enumerate(names):
        pi_e = rows["pi"]["max_abs_tracking_error"][i]
        cl_e = rows["luenberger"]["max_abs_tracking_error"][i]
        print(f"  {name:10s} {pi_e:14.3e} {cl_e:14.3e}")
    print(f"  disturbance estimate RMS error (PI): {[round(v, 4) for v in rows['pi']['rms_disturbance_estimation_error']]}")
    return rows

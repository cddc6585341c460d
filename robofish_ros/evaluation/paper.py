"""The paper's printed results (Tables 2-9), for side-by-side tables. Values exactly as printed."""

TABLE2 = {  # method: success %, Wilson CI %, arrival s (mean, sd), stretch (mean, sd), energy m^2/s (mean, sd)
    "TD3-CPG": (100.0, (96.30, 100.00), (14.756, 2.633), (1.139, 0.197), (1.325, 0.237)),
    "DDPG-CPG": (94.0, (87.52, 97.22), (15.570, 3.860), (1.212, 0.318), (1.479, 0.467)),
    "PPO-CPG": (77.0, (67.85, 84.16), (14.752, 3.270), (1.140, 0.236), (1.653, 0.649)),
    "PID-CPG": (89.0, (81.37, 93.75), (14.799, 2.159), (1.126, 0.130), (1.480, 0.469)),
    "TD3 (no CPG)": (93.0, (86.25, 96.57), (16.441, 2.206), (1.031, 0.036), (0.863, 0.109)),
}
TABLE3 = {  # method: sector: (successes, n, arrival mean, sd) -- None where the paper prints 'Failed'
    "TD3-CPG": {"front": (50, 50, 13.087, 1.391), "near_rear_right": (15, 15, 14.378, 1.299),
                "near_rear_left": (15, 15, 15.455, 1.651), "deep_rear_right": (10, 10, 18.324, 2.151),
                "deep_rear_left": (10, 10, 19.056, 1.734)},
    "DDPG-CPG": {"front": (50, 50, 13.255, 1.430), "near_rear_right": (15, 15, 15.417, 1.840),
                 "near_rear_left": (15, 15, 16.593, 2.360), "deep_rear_right": (4, 10, 23.940, 3.258),
                 "deep_rear_left": (10, 10, 22.495, 3.060)},
    "PPO-CPG": {"front": (49, 50, 13.224, 1.429), "near_rear_right": (15, 15, 15.255, 1.373),
                "near_rear_left": (9, 15, 20.050, 4.998), "deep_rear_right": (4, 10, 19.665, 2.643),
                "deep_rear_left": (0, 10, None, None)},
    "PID-CPG": {"front": (50, 50, 13.401, 1.418), "near_rear_right": (13, 15, 15.599, 0.945),
                "near_rear_left": (13, 15, 16.036, 1.184), "deep_rear_right": (6, 10, 18.293, 1.323),
                "deep_rear_left": (7, 10, 18.011, 0.795)},
    "TD3 (no CPG)": {"front": (50, 50, 14.980, 1.519), "near_rear_right": (15, 15, 17.434, 1.400),
                     "near_rear_left": (15, 15, 17.896, 1.739), "deep_rear_right": (7, 10, 19.056, 0.785),
                     "deep_rear_left": (6, 10, 19.443, 1.072)},
}
TABLE4 = {  # method: McNemar p, {metric: (mean diff, CI)} -- TD3-CPG minus the baseline
    "DDPG-CPG": (0.0412, {"arrival_time_s": (-1.118, (-1.517, -0.776)), "path_stretch": (-0.095, (-0.131, -0.065)),
                          "path_length_m": (-0.523, (-0.709, -0.363)), "energy_proxy_m2ps": (-0.102, (-0.139, -0.070))}),
    "PPO-CPG": (4.49e-6, {"arrival_time_s": (-0.909, (-1.374, -0.534)), "path_stretch": (-0.078, (-0.117, -0.047)),
                          "path_length_m": (-0.439, (-0.663, -0.260)), "energy_proxy_m2ps": (-0.086, (-0.129, -0.051))}),
    "PID-CPG": (0.0026, {"arrival_time_s": (-0.173, (-0.326, 0.000)), "path_stretch": (-0.018, (-0.031, -0.004)),
                         "path_length_m": (-0.095, (-0.167, -0.013)), "energy_proxy_m2ps": (-0.016, (-0.030, 0.001))}),
    "TD3 (no CPG)": (0.0233, {"arrival_time_s": (-2.113, (-2.245, -1.973)), "path_stretch": (0.086, (0.055, 0.120))}),
}
TABLE5 = {"successes": 49, "n": 50, "wilson": (89.50, 99.65), "arrival": (14.574, 3.489), "arrival_ci": (13.572, 15.576)}
TABLE6 = {"success": 98.0, "success_ci": (93.00, 99.45), "collision": 2.0, "collision_ci": (0.55, 7.00),
          "safe_pass": 98.0, "arrival": (13.884, 1.386), "stretch": (1.077, 0.041), "min_clearance": (0.551, 0.204),
          "speed": (0.422, 0.009), "energy": (2.397, 0.014), "abs_lambda": (1.633, 0.459)}
TABLE7 = {  # scenario: (geometry, successes, collisions, T50, T90, min clearance) of 12 trials
    1: ((0.50, 0.60, 0.70, 0.30, 1.60), 10, 2, 14.15, 16.09, 0.358),
    2: ((0.50, 0.65, 0.70, 0.30, 1.60), 11, 1, 14.68, 16.49, 0.336),
    3: ((0.50, 0.60, 0.90, 0.30, 1.60), 12, 0, 15.63, 16.36, 0.237),
    4: ((0.50, 0.65, 0.90, 0.30, 1.60), 11, 1, 14.01, 16.96, 0.343),
    5: ((0.60, 0.70, 0.70, 0.30, 1.60), 12, 0, 15.04, 17.26, 0.291),
    6: ((0.60, 0.75, 0.70, 0.30, 1.60), 10, 2, 14.89, 16.98, 0.301),
    7: ((0.60, 0.70, 0.90, 0.30, 1.60), 11, 0, 14.87, 16.69, 0.297),
    8: ((0.60, 0.75, 0.90, 0.30, 1.60), 11, 1, 15.10, 16.54, 0.284),
}
TABLE7_TOTAL = {"successes": 88, "n": 96, "collisions": 7, "success_ci": (84.41, 95.72), "collision_ci": (3.58, 14.29)}
TABLE9 = {  # current: stay % (mean, sd), bootstrap CI, d_mean, v_mean, lambda_mean, f_mean
    "constant": ((87.57, 12.81), (85.06, 90.02), (0.155, 0.032), (0.161, 0.031), (1.847, 0.537), (1.389, 0.075)),
    "gust": ((96.88, 10.79), (94.61, 98.75), (0.134, 0.041), (0.142, 0.014), (1.238, 0.308), (1.448, 0.059)),
}
JOINTS_NOCPG = {"saturation_theta2": (92.918, 6.716), "r2_theta1": (0.016, 0.016), "r2_theta2": (0.001, 0.001),
                "biomimetic_rate": 0.0}
TRAINING_MINUTES = 363  # the training time the paper reports, and where
TRAINING_PLATFORM = "MATLAB"
TRAINING_HARDWARE = "i9 + RTX 4080"

# Fig 5.1/5.2, θ = 0 (all vibrational energy normal to the floor).
closure: isotropic
particles: {restitution: 0.9}
bed: {mass_holdup: 5}
boundary: {kind: square, spacing_t: 0.22, spacing_alpha: 0.22, angle_deg: 90, size_ratio: 1, restitution: 0.9}
vibration: {energy: 4, theta_deg: 0, phi_deg: 0, phase_nt_deg: 90, phase_ntau_deg: 90}
solver: {mesh_intervals: 32, degree: 5}

# Figs 6.36/6.37 case: anisotropic closure, θ = 54.74°, n- and t-vibrations in phase (ξ_nt = 0).
# granmodel solve examples/fig6_driven.yaml --json out.json --plot out.png
closure: anisotropic
particles: {restitution: 0.9}
bed: {mass_holdup: 5}
boundary: {kind: square, spacing_t: 0.22, spacing_alpha: 0.22, angle_deg: 90, size_ratio: 1, restitution: 0.9}
vibration: {energy: 4, theta_deg: 54.74, phi_deg: 0, phase_nt_deg: 0, phase_ntau_deg: 90}

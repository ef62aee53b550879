# One any-size model trained on a distribution of office_procgen's train layouts: every
# episode draws a team size, a budget, a robot speed and a recognizer pair (uniformly and
# independently; cosearch.envs.mixture). The suite's variants lie outside these ranges
# (K = 20 s, 0.2 m/s, the weak and fast-weak recognizers) except the team of 4.
scenario: office_procgen
total_timesteps: 150000
any_size: true
randomize: |
  agents: {count: [2, 3, 4, 5, 6, 7, 8]}
  budget: [40.0, 60.0, 80.0]
  robot: {speed: [0.3, 0.5, 0.8]}
  recognizers:
    - - {name: fast, time: 0.5, effective_fraction: 0.5, detection: {kind: analytic, peak: 0.6, near: 0.3, far: 3.0, border_falloff: 0.4}}
      - {name: accurate, time: 2.0, effective_fraction: 0.5, detection: {kind: analytic, peak: 0.9, near: 0.3, far: 4.0, border_falloff: 0.2}}
    - - {name: fast, time: 0.5, effective_fraction: 0.5, detection: {kind: analytic, peak: 0.75, near: 0.3, far: 3.0, border_falloff: 0.4}}
      - {name: accurate, time: 2.0, effective_fraction: 0.5, detection: {kind: analytic, peak: 0.95, near: 0.3, far: 4.0, border_falloff: 0.2}}
    - - {name: fast, time: 0.5, effective_fraction: 0.5, detection: {kind: analytic, peak: 0.45, near: 0.3, far: 3.0, border_falloff: 0.4}}
      - {name: accurate, time: 2.0, effective_fraction: 0.5, detection: {kind: analytic, peak: 0.75, near: 0.3, far: 4.0, border_falloff: 0.2}}

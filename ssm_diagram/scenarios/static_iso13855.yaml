# NISTIR 7851 §9, static ISO 13855 trial: K_H = 2.0 m/s, K_R = 0.5 m/s,
# T_R = 0.41 s, A = 5.0 m/s^2, C_H = 0.9 m, C_R = 0.25 m, so S = 2.15 m and
# the contact threshold is 1.15 m. The mannequin makes four approaches.
# These are the embedded defaults, spelled out.
name: static_iso13855
description: "NISTIR 7851 §9 static ISO 13855 trial (K_H = 2.0 m/s, S = 2.15 m)"
ssm:
  mode: static
  human_speed: 2.0
  robot_speed: 0.5
  reaction_time: 0.41
  deceleration: 5.0
  human_margin: 0.9
  robot_margin: 0.25
  robot_margin_in_separation: false  # §9 prints S = 2.15 m, i.e. C = C_H
interface:
  programmed_speed: 0.5

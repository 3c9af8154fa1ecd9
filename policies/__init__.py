"""LAG-Fusion policy stack (torch lives here, never in lag_hw).

Modules, bottom up:
- actions: 10-D relative action steps, timestamped absolute ``Waypoints`` (step i at t_query + (i+1)/50 s)
- rebase: T_{2<-1} -> (A, b); rebase of clean actions, noisy samples and noise (numpy or torch)
- normalization: block-isotropic action normalization (A_n = A, b_n = S b + (I - A) c), F/T bounds
- diffusion: NoiseSchedule (DDPM 100, squaredcos_cap_v2), q_sample, denoising_loss, epsilon_fn (epsilon or sample prediction), DDIM (10 steps, eta 0)
- fusion: latency weights, FusionPlan, the LAG loop, synchronous composition, ablations
- nets: ConditionalUnet1D, ForcePolicy (MLP 600-256-16 + UNet [32, 64]), VisionPolicy (PointNet + readout + UNet)
- vision.pointcloud: RGB-D -> cropped, downsampled point cloud in the TCP frame
- checkpoint: safetensors weights + JSON config, refusal of mismatching architecture/schedule
- composer: LagComposer, what a planner calls (encode_vision at t1, query at t2 -> Waypoints)
- bench: ``lag-hw bench policy``
"""

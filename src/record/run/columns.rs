//! The per-tick columns of a run recording: buffered in `on_tick`, sent
//! with `send_columns` in chunks, and the event log.

use super::*;

impl RunRecorder {
    /// Copy one frame into the buffers.
    pub(super) fn push(&mut self, frame: &TickFrame<'_>) -> Result<()> {
        let Some(layout) = self.layout.as_mut() else {
            return Err(Error::Runtime("recording: on_tick before on_start".into()));
        };
        if frame.robots.len() != layout.n {
            return Err(Error::Runtime(format!(
                "recording: tick {} has {} robots, the scene has {}",
                frame.tick,
                frame.robots.len(),
                layout.n
            )));
        }
        if frame.kinematic.len() != layout.nk {
            return Err(Error::Runtime(format!(
                "recording: tick {} has {} kinematic states, the first frame had {}",
                frame.tick,
                frame.kinematic.len(),
                layout.nk
            )));
        }
        let b = &mut self.buf;
        b.time_s.push(frame.time_s);
        b.tick.push(i64::try_from(frame.tick).unwrap_or(i64::MAX));
        for (i, r) in frame.robots.iter().enumerate() {
            let t = f32x3(r.base.translation);
            b.base_t.push(t);
            b.base_q.push(f32x4(quat_normalized(r.base.rotation_xyzw)));
            let ground = [t[0], t[1], TRAJ_Z];
            b.traj.push(layout.prev[i]);
            b.traj.push(ground);
            layout.history[i].push(ground);
            layout.prev[i] = ground;
            b.dist.push(r.distance_to_target);
            b.cmd_v.push(r.cmd_v);
            b.cmd_w.push(r.cmd_omega);
            b.reversals.push(f64::from(r.speed_reversals));
            if layout.slide_filter {
                b.filtered.push(if r.filtered { 1.0 } else { 0.0 });
            }
            if layout.separation {
                b.separated.push(if r.separated { 1.0 } else { 0.0 });
            }
            if layout.avoidance {
                b.avoidance
                    .push(f64::from(u8::from(r.avoided) + u8::from(r.following)));
            }
            for w in 0..layout.nw {
                b.wheel_angle
                    .push(shapes::wrap_pi(r.wheel_angles[w]) as f32);
                b.wheel_speed.push(r.wheel_speeds[w]);
            }
        }
        if layout.recentre {
            b.recentre
                .extend(frame.recentre_offset_m.unwrap_or([f64::NAN; 2]));
        }
        let tgt = layout.target_xy;
        for (i, k) in frame.kinematic.iter().enumerate() {
            let p = [k.x as f32, k.y as f32, GHOST_Z];
            b.kin.push(layout.prev_kin[i]);
            b.kin.push(p);
            layout.prev_kin[i] = p;
            b.dist_kin.push((k.x - tgt[0]).hypot(k.y - tgt[1]));
        }
        self.last_tick = frame.tick;
        Ok(())
    }

    /// Send the buffered rows, if any.
    pub(super) fn flush(&mut self) -> Result<()> {
        let rows = self.buf.rows();
        if rows == 0 {
            return Ok(());
        }
        let (Some(sink), Some(layout)) = (self.sink.as_ref(), self.layout.as_ref()) else {
            return Ok(());
        };
        let rec = &sink.rec;
        let e = |err: &dyn std::fmt::Display| rec_err(sink.label(), err);
        let b = &self.buf;
        let (n, nw, nk) = (layout.n, layout.nw, layout.nk);
        let times = TimeColumn::new_duration_secs("sim_time", b.time_s.iter().copied());
        let ticks = TimeColumn::new_sequence("tick", b.tick.iter().copied());
        let idx = || [times.clone(), ticks.clone()];

        for i in 0..n {
            let tr = Transform3D::update_fields()
                .with_many_translation((0..rows).map(|r| b.base_t[r * n + i]))
                .with_many_quaternion((0..rows).map(|r| Quaternion::from_xyzw(b.base_q[r * n + i])))
                .columns_of_unit_batches()
                .map_err(|x| e(&x))?;
            rec.send_columns(layout.robot_paths[i].clone(), idx(), tr)
                .map_err(|x| e(&x))?;
            for w in 0..nw {
                let tr = Transform3D::update_fields()
                    .with_many_rotation_axis_angle((0..rows).map(|r| {
                        RotationAxisAngle::new(
                            [0.0, 1.0, 0.0],
                            Angle::from_radians(b.wheel_angle[r * n * nw + i * nw + w]),
                        )
                    }))
                    .columns_of_unit_batches()
                    .map_err(|x| e(&x))?;
                rec.send_columns(layout.spin_paths[i * nw + w].clone(), idx(), tr)
                    .map_err(|x| e(&x))?;
            }
        }

        let strips = |pts: &[[f32; 3]]| -> Vec<[[f32; 3]; 2]> {
            pts.chunks_exact(2).map(|s| [s[0], s[1]]).collect()
        };
        let traj = LineStrips3D::update_fields()
            .with_strips(strips(&b.traj))
            .columns(std::iter::repeat_n(n, rows))
            .map_err(|x| e(&x))?;
        rec.send_columns("world/trajectories", idx(), traj)
            .map_err(|x| e(&x))?;
        if nk > 0 {
            let kin = LineStrips3D::update_fields()
                .with_strips(strips(&b.kin))
                .columns(std::iter::repeat_n(nk, rows))
                .map_err(|x| e(&x))?;
            rec.send_columns("world/kinematic", idx(), kin)
                .map_err(|x| e(&x))?;
            let dk = Scalars::update_fields()
                .with_scalars(b.dist_kin.iter().copied())
                .columns(std::iter::repeat_n(nk, rows))
                .map_err(|x| e(&x))?;
            rec.send_columns("plots/distance_kinematic", idx(), dk)
                .map_err(|x| e(&x))?;
        }
        for (ent, vals, per_row) in [
            ("plots/distance", &b.dist, n),
            ("plots/cmd_v", &b.cmd_v, n),
            ("plots/cmd_omega", &b.cmd_w, n),
            ("plots/speed_reversals", &b.reversals, n),
            ("plots/wheel_speed", &b.wheel_speed, n * nw),
            (
                "plots/slide_filter",
                &b.filtered,
                if layout.slide_filter { n } else { 0 },
            ),
            (
                "plots/separation",
                &b.separated,
                if layout.separation { n } else { 0 },
            ),
            (
                "plots/avoidance",
                &b.avoidance,
                if layout.avoidance { n } else { 0 },
            ),
            (
                "plots/recentre_offset",
                &b.recentre,
                if layout.recentre { 2 } else { 0 },
            ),
        ] {
            if per_row == 0 {
                continue;
            }
            let cols = Scalars::update_fields()
                .with_scalars(vals.iter().copied())
                .columns(std::iter::repeat_n(per_row, rows))
                .map_err(|x| e(&x))?;
            rec.send_columns(ent, idx(), cols).map_err(|x| e(&x))?;
        }
        // The whole paths so far, at the last time of this chunk: what the
        // viewer shows at that time even without the accumulating view.
        let (Some(&t_last), Some(&k_last)) = (b.time_s.last(), b.tick.last()) else {
            return Ok(());
        };
        let paths = LineStrips3D::update_fields()
            .with_strips(layout.history.iter().cloned())
            .columns([n])
            .map_err(|x| e(&x))?;
        rec.send_columns(
            "world/paths",
            [
                TimeColumn::new_duration_secs("sim_time", [t_last]),
                TimeColumn::new_sequence("tick", [k_last]),
            ],
            paths,
        )
        .map_err(|x| e(&x))?;
        self.rows_sent += rows as u64;
        self.buf.clear();
        self.last_flush = Instant::now();
        Ok(())
    }

    pub(super) fn maybe_flush(&mut self) -> Result<()> {
        let due = if self.live {
            self.last_flush.elapsed() >= LIVE_FLUSH_INTERVAL
        } else {
            self.buf.rows() >= self.chunk_rows
        };
        if due {
            self.flush()?;
        }
        Ok(())
    }

    pub(super) fn log_text(&self, time_s: f64, text: String, level: &str) -> Result<()> {
        let sink = self.sink()?;
        let rec = &sink.rec;
        let rate = self.layout.as_ref().map_or(0.0, |l| l.control_rate_hz);
        if time_s.is_finite() {
            rec.set_duration_secs("sim_time", time_s.max(0.0));
            if rate.is_finite() && rate > 0.0 {
                rec.set_time_sequence("tick", (time_s * rate).round() as i64);
            }
        }
        let res = rec.log(
            "events",
            &TextLog::new(text).with_level(TextLogLevel::from(level)),
        );
        rec.reset_time();
        res.map_err(|x| rec_err(sink.label(), x))
    }
}

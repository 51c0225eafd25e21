//! The static scene of a run recording: ground, grid, target, obstacles,
//! the robots' bodies and wheels, the series styles and the blueprint.

use super::*;

impl RunRecorder {
    pub(super) fn log_scene(
        &self,
        scene: &SceneInfo,
        layout: &Layout,
        initial: &TickFrame<'_>,
    ) -> Result<()> {
        let sink = self.sink()?;
        let rec = &sink.rec;
        let e = |err| rec_err(sink.label(), err);
        rec.log_static("world", &ViewCoordinates::RIGHT_HAND_Z_UP())
            .map_err(e)?;

        let g = scene.ground_half_extent;
        if g.is_finite() && g > 0.0 {
            rec.log_static(
                "world/ground",
                &Boxes3D::from_centers_and_half_sizes(
                    [[0.0, 0.0, -0.005]],
                    [[g as f32, g as f32, 0.005]],
                )
                .with_colors([Color::from_rgb(GROUND_RGB[0], GROUND_RGB[1], GROUND_RGB[2])])
                .with_fill_mode(FillMode::Solid),
            )
            .map_err(e)?;
        }

        let [tx, ty] = [scene.target_xy[0] as f32, scene.target_xy[1] as f32];
        rec.log_static(
            "world/target/pole",
            &Cylinders3D::from_lengths_and_radii([1.2], [0.04])
                .with_centers([[tx, ty, 0.6]])
                .with_colors([Color::from_rgb(200, 30, 30)])
                .with_fill_mode(FillMode::Solid),
        )
        .map_err(e)?;
        let r = scene.success_radius;
        if r.is_finite() && r > 0.0 {
            let r = r as f32;
            rec.log_static(
                "world/target/success_radius",
                &Cylinders3D::from_lengths_and_radii([0.004], [r])
                    .with_centers([[tx, ty, 0.002]])
                    .with_colors([Color::from_unmultiplied_rgba(40, 180, 60, 90)])
                    .with_fill_mode(FillMode::Solid),
            )
            .map_err(e)?;
            let rim: Vec<[f32; 3]> = (0..=96)
                .map(|k| {
                    let a = k as f32 / 96.0 * std::f32::consts::TAU;
                    [tx + r * a.cos(), ty + r * a.sin(), 0.006]
                })
                .collect();
            rec.log_static(
                "world/target/success_radius",
                &LineStrips3D::new([rim])
                    .with_colors([Color::from_rgb(30, 140, 50)])
                    .with_radii([0.015]),
            )
            .map_err(e)?;
        }

        if let Some(slots) = initial.slots {
            let points: Vec<[f32; 3]> = slots
                .iter()
                .map(|s| [s[0] as f32, s[1] as f32, SLOT_Z])
                .collect();
            rec.log_static(
                "world/target/slots",
                &Points3D::new(points)
                    .with_radii([0.06])
                    .with_colors([Color::from_rgb(90, 90, 200)]),
            )
            .map_err(e)?;
        }

        for ob in &scene.obstacles {
            let p = path(&["world", "obstacles", &ob.name]);
            rec.log_static(
                p.clone(),
                &Transform3D::from_translation_rotation(
                    f32x3(ob.placed.pose.translation),
                    shapes::rr_quat(ob.placed.pose.rotation_xyzw),
                ),
            )
            .map_err(e)?;
            let local = crate::sim::observe::PlacedShape {
                shape: ob.placed.shape.clone(),
                pose: crate::sim::observe::Pose3::IDENTITY,
            };
            shapes::log_shapes_static(rec, &p, &[local], Color::from_rgb(120, 110, 100))
                .map_err(e)?;
        }

        let geo = &scene.robot_geometry;
        for (i, name) in layout.names.iter().enumerate() {
            let [cr, cg, cb] = robot_color(i);
            shapes::log_shapes_static(
                rec,
                &path(&["world", name, "chassis"]),
                &geo.chassis,
                Color::from_rgb(cr, cg, cb),
            )
            .map_err(e)?;
            for (w, (_, shape, _)) in geo.wheels.iter().take(layout.nw).enumerate() {
                // The joint origin, once, on the wheel; the spin about the
                // axle, per tick, on its child, which holds the shapes.
                let (t, rest) = layout.wheel_rest[w];
                rec.log_static(
                    layout.wheel_paths[i * layout.nw + w].clone(),
                    &Transform3D::from_translation_rotation(t, shapes::rr_quat(rest)),
                )
                .map_err(e)?;
                let wp = &layout.spin_paths[i * layout.nw + w];
                shapes::log_shapes_static(
                    rec,
                    wp,
                    std::slice::from_ref(shape),
                    Color::from_rgb(40, 40, 40),
                )
                .map_err(e)?;
                let Some((c, h)) = shapes::wheel_spoke(shape) else {
                    continue;
                };
                rec.log_static(
                    wp.clone(),
                    &Boxes3D::from_centers_and_half_sizes([c], [h])
                        .with_colors([Color::from_rgb(235, 200, 40)])
                        .with_fill_mode(FillMode::Solid),
                )
                .map_err(e)?;
            }
        }

        let colors: Vec<Color> = (0..layout.n)
            .map(|i| {
                let [r, g, b] = robot_color(i);
                Color::from_rgb(r, g, b)
            })
            .collect();
        rec.log_static(
            "world/trajectories",
            &LineStrips3D::update_fields()
                .with_colors(colors.clone())
                // In UI points: visible at any zoom of a 40 m field.
                .with_radii([Radius::new_ui_points(2.5)]),
        )
        .map_err(e)?;
        rec.log_static(
            "world/paths",
            &LineStrips3D::update_fields()
                .with_colors(colors.clone())
                .with_radii([Radius::new_ui_points(1.5)]),
        )
        .map_err(e)?;
        // The ghost: each robot's colour halfway to the ground's, thinner.
        let faint: Vec<Color> = (0..layout.n)
            .map(|i| {
                let c = robot_color(i);
                let mix = |k: usize| ((u16::from(c[k]) + u16::from(GROUND_RGB[k])) / 2) as u8;
                Color::from_rgb(mix(0), mix(1), mix(2))
            })
            .collect();
        rec.log_static(
            "world/kinematic",
            &LineStrips3D::update_fields()
                .with_colors(faint)
                .with_radii([Radius::new_ui_points(1.25)]),
        )
        .map_err(e)?;

        let ghost: Vec<Color> = (0..layout.n)
            .map(|i| {
                let [r, g, b] = robot_color(i);
                Color::from_unmultiplied_rgba(r, g, b, 110)
            })
            .collect();
        let mut series = vec![
            ("plots/distance", &colors),
            ("plots/distance_kinematic", &ghost),
            ("plots/cmd_v", &colors),
            ("plots/cmd_omega", &colors),
            ("plots/speed_reversals", &colors),
        ];
        if layout.slide_filter {
            series.push(("plots/slide_filter", &colors));
        }
        if layout.separation {
            series.push(("plots/separation", &colors));
        }
        for (ent, cols) in series {
            rec.log_static(
                ent,
                &SeriesLines::new()
                    .with_names(layout.names.iter().map(|n| n.as_str()))
                    .with_colors(cols.clone()),
            )
            .map_err(e)?;
        }
        let mut wnames = Vec::new();
        let mut wcols = Vec::new();
        for (i, n) in layout.names.iter().enumerate() {
            for (wname, _, _) in geo.wheels.iter().take(layout.nw) {
                wnames.push(format!("{n}/{wname}"));
                wcols.push(colors[i]);
            }
        }
        rec.log_static(
            "plots/wheel_speed",
            &SeriesLines::new().with_names(wnames).with_colors(wcols),
        )
        .map_err(e)?;
        if layout.recentre {
            rec.log_static(
                "plots/recentre_offset",
                &SeriesLines::new()
                    .with_names(["offset x", "offset y"])
                    .with_colors([Color::from_rgb(200, 60, 60), Color::from_rgb(60, 90, 200)]),
            )
            .map_err(e)?;
        }

        let (eye, look_at) = field_eye(scene, initial);
        let [tx, ty] = [scene.target_xy[0] as f32, scene.target_xy[1] as f32];
        let plot = |name: &str, entities: &[&str]| {
            Node::view("TimeSeries", name, "plots")
                .with_contents(entities)
                .with_whole_time_axis()
        };
        // A legend for up to a palette's worth of robots; beyond that it
        // would cover the plot (hovering a line names it).
        let legend = layout.n <= shapes::PALETTE_LEN;
        let mut plots = vec![
            plot(
                "distance to target (m)",
                &["+ $origin/distance", "+ $origin/distance_kinematic"],
            )
            .with_legend(legend),
            plot("commanded v (m/s)", &["+ $origin/cmd_v"]).with_legend(false),
            plot("commanded ω (rad/s)", &["+ $origin/cmd_omega"]).with_legend(false),
            plot("wheel speeds (rad/s)", &["+ $origin/wheel_speed"]).with_legend(false),
            plot("speed reversals so far", &["+ $origin/speed_reversals"]).with_legend(false),
        ];
        let mut plot_weights = vec![3.0, 2.0, 2.0, 2.0, 1.5];
        if layout.slide_filter {
            plots.push(
                plot("slide filter acting (1 = yes)", &["+ $origin/slide_filter"])
                    .with_legend(false),
            );
            plot_weights.push(1.5);
        }
        if layout.separation {
            plots.push(
                plot(
                    "separation layer acting (1 = yes)",
                    &["+ $origin/separation"],
                )
                .with_legend(false),
            );
            plot_weights.push(1.5);
        }
        if layout.recentre {
            plots.push(
                plot("re-centring offset (m)", &["+ $origin/recentre_offset"]).with_legend(true),
            );
            plot_weights.push(1.5);
        }
        let root = Node::horizontal(
            vec![
                Node::vertical(
                    vec![
                        Node::view("3D", "world", "world")
                            .accumulating(&["sim_time", "tick"])
                            .with_eye(eye, look_at)
                            .with_grid(1.0, GRID_Z, GRID_RGBA),
                        Node::horizontal(
                            vec![
                                Node::view("3D", "around the target", "world")
                                    .accumulating(&["sim_time", "tick"])
                                    .with_eye(
                                        [tx, ty - CLOSE_UP_BACK_M, CLOSE_UP_UP_M],
                                        [tx, ty, 0.2],
                                    )
                                    .with_grid(1.0, GRID_Z, GRID_RGBA),
                                Node::view("TextLog", "events", "events"),
                            ],
                            vec![1.0, 1.0],
                        ),
                    ],
                    vec![5.0, 2.0],
                ),
                Node::vertical(plots, plot_weights),
            ],
            vec![3.0, 2.0],
        );
        blueprint::send(rec, RUN_APP_ID, &root, "sim_time").map_err(e)?;
        Ok(())
    }
}

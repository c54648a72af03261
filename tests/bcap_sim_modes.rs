//! The simulated controller's slave modes, driven sans-IO with a fake clock:
//! no sockets, no sleeps, every time is a number the test chooses. Cycle
//! 8 ms (the RC8's), so cycle boundaries are at 8, 16, 24 ... ms.

use std::time::Duration;

use hqp::bcap::sim::{
    CONTROLLER_HANDLE, ConnId, Controller, ERROR_CODE_VARIABLE, ROBOT_HANDLE, Response, SimSettings,
};
use hqp::bcap::{FuncId, Hresult, Request, Variant};
use hqp::model::{KinematicState, Model};

fn ms(t: f64) -> Duration {
    Duration::from_secs_f64(t * 1e-3)
}

struct Bench {
    c: Controller,
    conn: ConnId,
    serial: u16,
}

impl Bench {
    fn new(settings: SimSettings) -> Bench {
        let mut c = Controller::new(settings).unwrap();
        c.connect(ConnId(1));
        Bench {
            c,
            conn: ConnId(1),
            serial: 0,
        }
    }

    fn call(&mut self, func: FuncId, args: Vec<Variant>, t: f64) -> Response {
        self.serial += 1;
        let req = Request {
            serial: self.serial,
            reserved: 0,
            func,
            args,
        };
        let r = self.c.handle(self.conn, &req, ms(t));
        assert_eq!(r.reply.serial, self.serial);
        r
    }

    fn exec(&mut self, command: &str, param: Variant, t: f64) -> Response {
        let args = vec![
            Variant::I4(ROBOT_HANDLE),
            Variant::Bstr(command.into()),
            param,
        ];
        self.call(FuncId::RobotExecute, args, t)
    }

    fn ok(&mut self, command: &str, param: Variant, t: f64) -> Response {
        let r = self.exec(command, param, t);
        assert_eq!(r.reply.hresult, Hresult::S_OK, "{command}");
        r
    }

    fn ctrl(&mut self, command: &str, t: f64) -> Response {
        let args = vec![
            Variant::I4(CONTROLLER_HANDLE),
            Variant::Bstr(command.into()),
            Variant::Empty,
        ];
        self.call(FuncId::ControllerExecute, args, t)
    }

    /// Opens the robot, takes the arm, motor on, enters `word` at `t`.
    fn enter(&mut self, word: i32, t: f64) {
        let bstr = |s: &str| Variant::Bstr(s.into());
        self.call(FuncId::ServiceStart, vec![bstr("")], t);
        let r = self.call(
            FuncId::ControllerConnect,
            vec![
                bstr(""),
                bstr("CaoProv.DENSO.VRC"),
                bstr("localhost"),
                bstr(""),
            ],
            t,
        );
        assert_eq!(r.reply.hresult, Hresult::S_OK);
        let args = vec![Variant::I4(CONTROLLER_HANDLE), bstr("Arm"), bstr("")];
        self.call(FuncId::ControllerGetRobot, args, t);
        self.ok("TakeArm", Variant::I4Array(vec![0, 1]), t);
        self.ok("Motor", Variant::I4Array(vec![1, 0]), t);
        self.ok("slvChangeMode", Variant::I4(word), t);
    }

    fn joints_deg(&mut self, t: f64) -> Vec<f64> {
        self.c
            .status(ms(t))
            .joints
            .iter()
            .map(|q| q.to_degrees())
            .collect()
    }
}

/// A J pose with J1 at `j1` \[deg\].
fn j(j1: f64) -> Variant {
    let mut v = vec![0.0; 8];
    v[0] = j1;
    Variant::R8Array(v)
}

fn r8(r: &Response) -> Vec<f64> {
    r.reply
        .value()
        .and_then(Variant::as_r8_slice)
        .unwrap()
        .to_vec()
}

#[test]
fn sync_wait_releases_each_reply_at_the_cycle_that_takes_the_target() {
    let mut b = Bench::new(SimSettings::default());
    b.enter(0x202, 1.0);
    let r = b.ok("slvMove", j(0.5), 3.0);
    assert_eq!(r.release_at, ms(8.0), "blocks to the next cycle");
    assert_eq!(r8(&r)[0], 0.5, "the reply carries the pose at release");
    assert_eq!(b.joints_deg(7.9)[0], 0.0, "not consumed before the cycle");
    assert_eq!(b.joints_deg(8.0)[0], 0.5);
    // The next target, sent as the reply arrives, takes the next cycle.
    let r = b.ok("slvMove", j(1.0), 8.2);
    assert_eq!(r.release_at, ms(16.0));
    // One sent before the previous one was released queues behind it.
    let r = b.ok("slvMove", j(1.5), 8.3);
    assert_eq!(r.release_at, ms(24.0));
    let s = b.c.status(ms(24.0));
    assert_eq!((s.targets_received, s.targets_consumed), (3, 3));
    assert_eq!(s.targets_dropped, 0);
    assert_eq!(s.slave_mode, Some(0x202));
    // A caller paced by the replies never runs late: 100 more cycles.
    let mut t = 24.0;
    for k in 0..100 {
        let r = b.ok("slvMove", j(1.5 + 0.01 * f64::from(k)), t + 0.3);
        t = r.release_at.as_secs_f64() * 1e3;
    }
    let s = b.c.status(ms(t));
    assert_eq!(s.targets_consumed, 103);
    assert_eq!(s.starved_cycles, 0);
    assert!((t - 24.0 - 800.0).abs() < 1e-6, "one cycle each: {t}");
}

#[test]
fn async_newest_target_wins_and_the_rest_count_as_dropped() {
    let mut b = Bench::new(SimSettings::default());
    b.enter(0x102, 0.5);
    // A 500 Hz caller: targets at 1, 3, 5, 7 ms in each 8 ms cycle.
    let mut sent = Vec::new();
    for k in 0..40 {
        let t = 1.0 + 2.0 * f64::from(k);
        let target = 0.1 * f64::from(k + 1);
        let r = b.ok("slvMove", j(target), t);
        assert_eq!(r.release_at, ms(t), "the reply returns at once");
        sent.push((t, target));
        // The reply carries the pose before this target is consumed: the
        // newest target sent before the last cycle boundary.
        let boundary = (t / 8.0).floor() * 8.0;
        let expected = sent
            .iter()
            .rev()
            .find(|(ts, _)| *ts < boundary)
            .map_or(0.0, |(_, v)| *v);
        assert!((r8(&r)[0] - expected).abs() < 1e-12, "at {t} ms");
    }
    let s = b.c.status(ms(80.0));
    assert_eq!(s.targets_received, 40);
    assert_eq!(s.cycles, 10);
    assert_eq!(s.targets_consumed, 10, "one per cycle");
    assert_eq!(s.targets_dropped, 30, "three of four overwritten");
    assert!((s.joints[0].to_degrees() - 4.0).abs() < 1e-12);
    assert_eq!(s.slave_mode, Some(0x102));
}

#[test]
fn buffered_mode_answers_buf_full_and_stays_in_slave_mode() {
    let mut b = Bench::new(SimSettings::default());
    b.enter(0x002, 0.0);
    for k in 1..=3 {
        let r = b.ok("slvMove", j(0.1 * f64::from(k)), 1.0);
        assert_eq!(r.release_at, ms(1.0));
    }
    let r = b.exec("slvMove", j(0.4), 1.5);
    assert_eq!(r.reply.hresult, Hresult::E_BUF_FULL);
    assert_eq!(
        r.reply.args,
        vec![Variant::Empty],
        "argc 1, like Denso's server"
    );
    let s = b.c.status(ms(2.0));
    assert_eq!(s.slave_mode, Some(0x002), "E_BUF_FULL is not an error exit");
    assert_eq!((s.buffer_full, s.error_code), (1, None));
    // The 8 ms cycle takes one: room for one more, then full again.
    b.ok("slvMove", j(0.4), 8.5);
    assert_eq!(
        b.exec("slvMove", j(0.5), 8.6).reply.hresult,
        Hresult::E_BUF_FULL
    );
    let s = b.c.status(ms(32.0));
    assert_eq!(s.targets_consumed, 4, "one per cycle, in order");
    assert!((s.joints[0].to_degrees() - 0.4).abs() < 1e-12);
    assert_eq!(s.buffer_full, 2);
}

#[test]
fn late_command_leaves_slave_mode_and_needs_clear_error() {
    let mut b = Bench::new(SimSettings {
        late_command_deadline: ms(20.0),
        ..SimSettings::default()
    });
    b.enter(0x102, 0.0);
    b.ok("slvMove", j(0.1), 1.0);
    // Consumed at 8 ms; 16 ms is starved but within 20 ms of the target.
    let s = b.c.status(ms(23.9));
    assert_eq!(s.slave_mode, Some(0x102));
    assert_eq!((s.targets_consumed, s.starved_cycles), (1, 1));
    // 24 ms: starved, 23 ms after the last target: late.
    let s = b.c.status(ms(24.0));
    assert_eq!(s.slave_mode, None, "the robot leaves slave mode");
    assert_eq!(s.error_code, Some(Hresult::E_SLAVE_COMMAND_LATE));
    assert!(!s.motor_on);
    assert_eq!(s.slave_errors, 1);
    let r = b.exec("slvMove", j(0.1), 30.0);
    assert_eq!(r.reply.hresult, Hresult(0x8420_1482_u32 as i32));
    assert_eq!(r.reply.args, vec![Variant::Empty]);
    let r = b.exec("slvMove", j(0.1), 31.0);
    assert_eq!(r.reply.hresult, Hresult::E_NOT_IN_SLAVE_MODE);
    // Re-entry and motor on are refused with the latched code until ClearError.
    let r = b.exec("slvChangeMode", Variant::I4(0x102), 32.0);
    assert_eq!(r.reply.hresult, Hresult::E_SLAVE_COMMAND_LATE);
    let r = b.exec("Motor", Variant::I4Array(vec![1, 0]), 32.0);
    assert_eq!(r.reply.hresult, Hresult::E_SLAVE_COMMAND_LATE);
    // @ERROR_CODE and GetCurErrorInfo report it; ClearError is refused in slave mode only.
    let args = vec![
        Variant::I4(CONTROLLER_HANDLE),
        Variant::Bstr("@ERROR_CODE".into()),
        Variant::Bstr(String::new()),
    ];
    let var = b.call(FuncId::ControllerGetVariable, args, 33.0);
    assert_eq!(var.reply.value(), Some(&Variant::I4(ERROR_CODE_VARIABLE)));
    let v = b.call(
        FuncId::VariableGetValue,
        vec![Variant::I4(ERROR_CODE_VARIABLE)],
        33.0,
    );
    assert_eq!(v.reply.value(), Some(&Variant::I4(0x8420_1482_u32 as i32)));
    let info = b.ctrl("GetCurErrorInfo", 33.0);
    let Some(Variant::VariantArray(items)) = info.reply.value() else {
        panic!("{info:?}")
    };
    assert_eq!(items[0], Variant::I4(0x8420_1482_u32 as i32));
    assert_eq!(b.ctrl("ClearError", 34.0).reply.hresult, Hresult::S_OK);
    b.ok("Motor", Variant::I4Array(vec![1, 0]), 35.0);
    b.ok("slvChangeMode", Variant::I4(0x102), 36.0);
    assert_eq!(
        b.ctrl("ClearError", 37.0).reply.hresult,
        Hresult::E_ACCESSDENIED,
        "not in slave mode"
    );
    b.ok("slvMove", j(0.2), 37.0);
    assert_eq!(b.c.status(ms(40.0)).slave_mode, Some(0x102));
}

#[test]
fn a_step_above_the_velocity_limit_is_an_error_exit() {
    let mut b = Bench::new(SimSettings::default());
    b.enter(0x202, 0.0);
    // J1: 3.93 rad/s × 8 ms = 1.8 deg per cycle.
    let r = b.exec("slvMove", j(2.0), 1.0);
    assert_eq!(r.reply.hresult, Hresult::joint_velocity_too_large(1));
    let s = b.c.status(ms(2.0));
    assert_eq!(s.slave_mode, None);
    assert_eq!(s.error_code, Some(Hresult::joint_velocity_too_large(1)));
    // A malformed pose ends slave mode without latching an error.
    b.ctrl("ClearError", 3.0);
    b.ok("Motor", Variant::I4Array(vec![1, 0]), 3.0);
    b.ok("slvChangeMode", Variant::I4(0x202), 3.0);
    let r = b.exec("slvMove", Variant::R8Array(vec![0.0; 7]), 4.0);
    assert_eq!(r.reply.hresult, Hresult::E_INVALIDARG);
    let s = b.c.status(ms(5.0));
    assert_eq!((s.slave_mode, s.error_code), (None, None));
}

/// The VS050 flange pose at joints \[deg\], from the crate's model.
fn flange(joints_deg: &[f64]) -> nalgebra::Isometry3<f64> {
    let urdf = concat!(env!("CARGO_MANIFEST_DIR"), "/data/vs050.urdf");
    let model = Model::from_urdf_file(urdf).unwrap();
    let id = model.frame_id("flange").unwrap();
    let mut state = KinematicState::new(std::sync::Arc::new(model));
    let q: Vec<f64> = joints_deg[..6].iter().map(|d| d.to_radians()).collect();
    state.update(&q).unwrap();
    *state.frame_pose(id).unwrap()
}

#[test]
fn receive_formats_shape_the_reply_and_p_and_t_come_from_the_model() {
    let mut b = Bench::new(SimSettings::default());
    b.enter(0x202, 0.0);
    // The ROS driver's 0x0124: [P7 then J8, MiniIO, HandIO].
    b.ok("slvRecvFormat", Variant::I4(0x0124), 0.5);
    let r = b.ok("slvMove", j(1.0), 1.0);
    let Some(Variant::VariantArray(items)) = r.reply.value() else {
        panic!("{r:?}")
    };
    assert_eq!(items.len(), 3);
    assert_eq!(&items[1..], &[Variant::I4(0), Variant::I4(0)]);
    let pj = items[0].as_r8_slice().unwrap();
    assert_eq!(pj.len(), 15);
    assert_eq!(pj[7], 1.0, "J1 after P");
    let pose = flange(&pj[7..]);
    let t = pose.translation.vector * 1e3;
    for (got, want) in pj[..3].iter().zip([t.x, t.y, t.z]) {
        assert!((got - want).abs() < 1e-9, "{got} vs {want} mm");
    }
    let (rx, ry, rz) = pose.rotation.euler_angles();
    for (got, want) in pj[3..6].iter().zip([rx, ry, rz]) {
        assert!((got - want.to_degrees()).abs() < 1e-9);
    }
    // Timestamp + T then J, in µs: [I4 time, T10 then J8].
    b.ok("slvRecvFormat", Variant::I4Array(vec![0x0015, 1]), 9.0);
    let r = b.ok("slvMove", j(1.5), 9.0);
    let Some(Variant::VariantArray(items)) = r.reply.value() else {
        panic!("{r:?}")
    };
    assert_eq!(items[0], Variant::I4(16_000), "released at 16 ms");
    let tj = items[1].as_r8_slice().unwrap();
    assert_eq!(tj.len(), 18);
    let m = flange(&tj[10..]).rotation.to_rotation_matrix();
    for k in 0..3 {
        assert!((tj[3 + k] - m.matrix()[(k, 1)]).abs() < 1e-12, "O vector");
        assert!((tj[6 + k] - m.matrix()[(k, 2)]).abs() < 1e-12, "A vector");
    }
    // UserIO is not modelled; a pose kind without J is accepted by the controller.
    let r = b.exec("slvRecvFormat", Variant::I4(0x0202), 17.0);
    assert_eq!(r.reply.hresult, Hresult::E_INVALIDARG);
    assert_eq!(b.c.status(ms(17.0)).recv_format, 0x0015);
}

#[test]
fn p_pose_targets_are_solved_to_joints() {
    let mut b = Bench::new(SimSettings {
        initial_joints: vec![0.0, 0.3, 1.6, 0.0, 0.8, 0.0],
        ..SimSettings::default()
    });
    b.enter(0x201, 0.0);
    let mut p = r8(&b.ok("CurPos", Variant::Empty, 0.5));
    assert_eq!(p.len(), 7);
    p[0] += 0.5; // [mm]
    p[5] += 0.2; // [deg]
    let r = b.ok("slvMove", Variant::R8Array(p.clone()), 1.0);
    assert_eq!(r.release_at, ms(8.0));
    let joints = r8(&r);
    let pose = flange(&joints);
    let t = pose.translation.vector * 1e3;
    assert!((t.x - p[0]).abs() < 1e-6 && (t.y - p[1]).abs() < 1e-6);
    let want = nalgebra::UnitQuaternion::from_euler_angles(
        p[3].to_radians(),
        p[4].to_radians(),
        p[5].to_radians(),
    );
    assert!(pose.rotation.angle_to(&want) < 1e-8, "RX, RY, RZ reached");
    assert!((joints[0] - 0.0).abs() > 1e-6, "the arm moved");
    // A T pose whose O and A vectors are not orthonormal is refused.
    b.ok("slvChangeMode", Variant::I4(0x203), 9.0);
    let mut t10 = vec![0.0; 10];
    t10[3] = 1.0;
    t10[6] = 1.0;
    let r = b.exec("slvMove", Variant::R8Array(t10), 10.0);
    assert_eq!(r.reply.hresult, Hresult::E_INVALIDARG);
}

#[test]
fn long_calls_are_held_with_heartbeats_not_slept() {
    let mut b = Bench::new(SimSettings {
        motor_on_delay: ms(900.0),
        ..SimSettings::default()
    });
    let bstr = |s: &str| Variant::Bstr(s.into());
    b.call(FuncId::ServiceStart, vec![bstr("WDT=400")], 0.0);
    b.call(
        FuncId::ControllerConnect,
        vec![bstr(""), bstr("CaoProv.DENSO.VRC"), bstr(""), bstr("")],
        0.0,
    );
    let args = vec![Variant::I4(CONTROLLER_HANDLE), bstr(""), bstr("")];
    b.call(FuncId::ControllerGetRobot, args, 0.0);
    let r = b.ok("Motor", Variant::I4Array(vec![1, 0]), 5.0);
    assert_eq!(r.release_at, ms(905.0));
    assert_eq!(r.heartbeat, Some(ms(400.0)));
    // The RC8 name is PC-side ORiN's: refused by default.
    let r = b.call(
        FuncId::ControllerConnect,
        vec![bstr(""), bstr("CaoProv.DENSO.RC8"), bstr(""), bstr("")],
        6.0,
    );
    assert_eq!(r.reply.hresult, Hresult::E_INVALIDARG);
}

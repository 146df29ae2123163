// NOT COMPILED HERE: a minimal KUKA Sunrise.OS robot application for `mpic run --robot iiwa`.
// Build it in Sunrise.Workbench with the FRI option package installed (Sunrise.FRI); the class and
// method names are those of the Sunrise FRI API (com.kuka.connectivity.fastRobotInterface).
// It opens an FRI session towards the controller PC, waits for a good connection, then runs a
// position hold in joint impedance mode with ZERO stiffness and the FRI overlay in TORQUE client
// command mode: the robot compensates gravity with the tool's load data and adds the torques mpic
// sends; the joint positions mpic sends must stay close to the measured ones (safety checks).
package application;

import java.util.concurrent.TimeUnit;
import java.util.concurrent.TimeoutException;

import javax.inject.Inject;
import javax.inject.Named;

import com.kuka.connectivity.fastRobotInterface.ClientCommandMode;
import com.kuka.connectivity.fastRobotInterface.FRIConfiguration;
import com.kuka.connectivity.fastRobotInterface.FRIJointOverlay;
import com.kuka.connectivity.fastRobotInterface.FRISession;
import com.kuka.roboticsAPI.applicationModel.RoboticsAPIApplication;
import com.kuka.roboticsAPI.deviceModel.LBR;
import com.kuka.roboticsAPI.geometricModel.Tool;
import com.kuka.roboticsAPI.motionModel.PositionHold;
import com.kuka.roboticsAPI.motionModel.controlModeModel.JointImpedanceControlMode;

import static com.kuka.roboticsAPI.motionModel.BasicMotions.ptp;

public class MpicTorqueOverlay extends RoboticsAPIApplication {
    @Inject private LBR lbr;
    // the tool with its CALIBRATED load data (mass, centre of mass, inertia): the robot's gravity
    // compensation uses it. Create it in the Sunrise project ("Tool" template) and attach it here.
    @Inject @Named("MpicProbe") private Tool tool;

    private static final String CLIENT_IP = "192.170.10.1";   // the controller PC (mpic run)
    private static final int SEND_PERIOD_MS = 2;                // 500 Hz, as in the paper
    private static final double DURATION_S = 60.0;              // the overlay's length

    @Override
    public void initialize() {
        tool.attachTo(lbr.getFlange());
    }

    @Override
    public void run() {
        lbr.move(ptp(0.0, Math.toRadians(49.2), 0.0, Math.toRadians(-95.3), 0.0, Math.toRadians(35.4), 0.0)
                 .setJointVelocityRel(0.2));

        FRIConfiguration conf = FRIConfiguration.createRemoteConfiguration(lbr, CLIENT_IP);
        conf.setSendPeriodMilliSec(SEND_PERIOD_MS);
        conf.setReceiveMultiplier(1);
        FRISession session = new FRISession(conf);
        try {
            session.await(10, TimeUnit.SECONDS);                  // quality GOOD or better
        } catch (TimeoutException e) {
            getLogger().error("FRI connection to " + CLIENT_IP + " not established: " + e.getMessage());
            session.close();
            return;
        }
        FRIJointOverlay overlay = new FRIJointOverlay(session, ClientCommandMode.TORQUE);

        JointImpedanceControlMode zero = new JointImpedanceControlMode(0, 0, 0, 0, 0, 0, 0);  // stiffness 0
        zero.setDampingForAllJoints(0.0);
        lbr.move(new PositionHold(zero, DURATION_S, TimeUnit.SECONDS).addMotionOverlay(overlay));

        session.close();                                           // mpic run sees IDLE and exits 0
    }
}

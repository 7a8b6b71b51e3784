// A ROS 2 robot stand-in on Fast DDS (ROS 2's default middleware), independent of hybridnav's Python DDS stack:
// publishes /scan (LaserScan_, 360 ranges of 3 m) and /odom at 10 Hz and a latched goal, for SCAN_S seconds; then
// publishes /odom alone for QUIET_S seconds; prints every /cmd_vel it receives as "cmd <t_s> <v> <w>".
// usage: peer SCAN_S QUIET_S   (domain: ROS_DOMAIN_ID)
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <mutex>
#include <thread>

#include <fastdds/dds/domain/DomainParticipant.hpp>
#include <fastdds/dds/domain/DomainParticipantFactory.hpp>
#include <fastdds/dds/publisher/DataWriter.hpp>
#include <fastdds/dds/publisher/Publisher.hpp>
#include <fastdds/dds/subscriber/DataReader.hpp>
#include <fastdds/dds/subscriber/DataReaderListener.hpp>
#include <fastdds/dds/subscriber/SampleInfo.hpp>
#include <fastdds/dds/subscriber/Subscriber.hpp>
#include <fastdds/dds/topic/Topic.hpp>
#include <fastdds/dds/topic/TypeSupport.hpp>

#include "ros2_navPubSubTypes.h"

using namespace eprosima::fastdds::dds;
using Clock = std::chrono::steady_clock;
static const Clock::time_point t0 = Clock::now();
static std::mutex out_mutex;

static double since_start() { return std::chrono::duration<double>(Clock::now() - t0).count(); }

class CmdListener : public DataReaderListener {
  void on_data_available(DataReader* reader) override {
    geometry_msgs::msg::dds_::Twist_ msg;
    SampleInfo info;
    while (reader->take_next_sample(&msg, &info) == ReturnCode_t::RETCODE_OK) {
      if (!info.valid_data) continue;
      std::lock_guard<std::mutex> lock(out_mutex);
      std::printf("cmd %.3f %.6f %.6f\n", since_start(), msg.linear().x(), msg.angular().z());
      std::fflush(stdout);
    }
  }
};

int main(int argc, char** argv) {
  const double scan_s = argc > 1 ? std::atof(argv[1]) : 10.0;
  const double quiet_s = argc > 2 ? std::atof(argv[2]) : 3.0;
  const char* dom = std::getenv("ROS_DOMAIN_ID");
  const int domain = dom ? std::atoi(dom) : 0;
  DomainParticipant* dp = DomainParticipantFactory::get_instance()->create_participant(domain, PARTICIPANT_QOS_DEFAULT);
  if (!dp) return 2;
  TypeSupport scan_t(new sensor_msgs::msg::dds_::LaserScan_PubSubType());
  TypeSupport odom_t(new nav_msgs::msg::dds_::Odometry_PubSubType());
  TypeSupport goal_t(new geometry_msgs::msg::dds_::PoseStamped_PubSubType());
  TypeSupport twist_t(new geometry_msgs::msg::dds_::Twist_PubSubType());
  for (TypeSupport* t : {&scan_t, &odom_t, &goal_t, &twist_t}) t->register_type(dp);
  Topic* scan_topic = dp->create_topic("rt/scan", scan_t.get_type_name(), TOPIC_QOS_DEFAULT);
  Topic* odom_topic = dp->create_topic("rt/odom", odom_t.get_type_name(), TOPIC_QOS_DEFAULT);
  Topic* goal_topic = dp->create_topic("rt/move_base_simple/goal", goal_t.get_type_name(), TOPIC_QOS_DEFAULT);
  Topic* cmd_topic = dp->create_topic("rt/cmd_vel", twist_t.get_type_name(), TOPIC_QOS_DEFAULT);
  Publisher* pub = dp->create_publisher(PUBLISHER_QOS_DEFAULT);
  Subscriber* sub = dp->create_subscriber(SUBSCRIBER_QOS_DEFAULT);

  DataWriterQos sensor = DATAWRITER_QOS_DEFAULT;  // ROS 2's sensor-data profile
  sensor.reliability().kind = BEST_EFFORT_RELIABILITY_QOS;
  sensor.durability().kind = VOLATILE_DURABILITY_QOS;
  sensor.history().kind = KEEP_LAST_HISTORY_QOS;
  sensor.history().depth = 5;
  DataWriterQos reliable = DATAWRITER_QOS_DEFAULT;  // ROS 2's default profile
  reliable.reliability().kind = RELIABLE_RELIABILITY_QOS;
  reliable.durability().kind = VOLATILE_DURABILITY_QOS;
  reliable.history().kind = KEEP_LAST_HISTORY_QOS;
  reliable.history().depth = 10;
  DataWriterQos latched = reliable;  // a latched goal: transient local, keep last 1
  latched.durability().kind = TRANSIENT_LOCAL_DURABILITY_QOS;
  latched.history().depth = 1;
  DataWriter* scan_w = pub->create_datawriter(scan_topic, sensor);
  DataWriter* odom_w = pub->create_datawriter(odom_topic, reliable);
  DataWriter* goal_w = pub->create_datawriter(goal_topic, latched);
  DataReaderQos rq = DATAREADER_QOS_DEFAULT;
  rq.reliability().kind = RELIABLE_RELIABILITY_QOS;
  rq.history().kind = KEEP_LAST_HISTORY_QOS;
  rq.history().depth = 10;
  CmdListener listener;
  DataReader* cmd_r = sub->create_datareader(cmd_topic, rq, &listener);
  if (!scan_w || !odom_w || !goal_w || !cmd_r) return 3;

  geometry_msgs::msg::dds_::PoseStamped_ goal;
  goal.header().frame_id("map");
  goal.pose().position().x(1.5);
  goal.pose().position().y(1.5);
  goal.pose().orientation().w(1.0);
  goal_w->write(&goal);
  sensor_msgs::msg::dds_::LaserScan_ scan;
  scan.header().frame_id("base_scan");
  scan.angle_min(0.0f);
  scan.angle_increment(0.017453292f);
  scan.angle_max(359 * 0.017453292f);
  scan.range_min(0.12f);
  scan.range_max(3.5f);
  scan.ranges(std::vector<float>(360, 3.0f));
  nav_msgs::msg::dds_::Odometry_ odom;
  odom.header().frame_id("odom");
  odom.child_frame_id("base_footprint");
  odom.pose().pose().position().x(-1.5);
  odom.pose().pose().position().y(-1.5);
  odom.pose().pose().orientation().w(1.0);
  {
    std::lock_guard<std::mutex> lock(out_mutex);
    std::printf("up domain %d\n", domain);
    std::fflush(stdout);
  }
  bool said_quiet = false;
  while (since_start() < scan_s + quiet_s) {
    const double t = since_start();
    const int32_t sec = static_cast<int32_t>(t);
    scan.header().stamp().sec(sec);
    odom.header().stamp().sec(sec);
    if (t < scan_s) {
      scan_w->write(&scan);
      goal_w->write(&goal);
    } else if (!said_quiet) {
      std::lock_guard<std::mutex> lock(out_mutex);
      std::printf("quiet %.3f\n", t);
      std::fflush(stdout);
      said_quiet = true;
    }
    odom_w->write(&odom);
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  dp->delete_contained_entities();
  DomainParticipantFactory::get_instance()->delete_participant(dp);
  return 0;
}

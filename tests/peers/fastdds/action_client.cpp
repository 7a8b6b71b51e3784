// A NavigateToPose action client on Fast DDS (ROS 2's default middleware), independent of hybridnav's Python DDS
// stack: the action's three services and two topics as rcl_action names them, the services in rmw_cyclonedds_cpp's
// mapping (nav2_action.idl). Written for hybridnav's interop test.
//
// usage: action_client X Y [CANCEL_AFTER_S [TIMEOUT_S [FRAME]]]   (domain: ROS_DOMAIN_ID)
//   sends a goal at (X, Y) in FRAME (default map); with CANCEL_AFTER_S > 0 cancels it that many seconds after
//   acceptance; prints "accepted A", "feedback T D X Y" for each feedback message of its goal, "cancel CODE N",
//   "status S" (the goal's last state on the status topic) and "result STATUS ERROR_CODE ERROR_MSG".
//   Exit 0 once a result came, 4 when the server never matched, 5 on a timeout.
#include <array>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <random>
#include <string>
#include <thread>

#include <fastdds/dds/domain/DomainParticipant.hpp>
#include <fastdds/dds/domain/DomainParticipantFactory.hpp>
#include <fastdds/dds/publisher/DataWriter.hpp>
#include <fastdds/dds/publisher/Publisher.hpp>
#include <fastdds/dds/subscriber/DataReader.hpp>
#include <fastdds/dds/subscriber/SampleInfo.hpp>
#include <fastdds/dds/subscriber/Subscriber.hpp>
#include <fastdds/dds/topic/Topic.hpp>
#include <fastdds/dds/topic/TypeSupport.hpp>

#include "nav2_actionPubSubTypes.h"

using namespace eprosima::fastdds::dds;
namespace act = nav2_msgs::action::dds_;
namespace srv = action_msgs::srv::dds_;
using Clock = std::chrono::steady_clock;
static const Clock::time_point t0 = Clock::now();

static double since_start() { return std::chrono::duration<double>(Clock::now() - t0).count(); }
static void sleep_ms(int ms) { std::this_thread::sleep_for(std::chrono::milliseconds(ms)); }

struct Endpoints {
  DomainParticipant* dp;
  Publisher* pub;
  Subscriber* sub;
  DataWriterQos wq;
  DataReaderQos rq;

  Topic* topic(const std::string& name, TypeSupport& t) {
    t.register_type(dp);
    return dp->create_topic(name, t.get_type_name(), TOPIC_QOS_DEFAULT);
  }
  DataWriter* writer(const std::string& name, TypeSupport& t) { return pub->create_datawriter(topic(name, t), wq); }
  DataReader* reader(const std::string& name, TypeSupport& t, const DataReaderQos& q) {
    return sub->create_datareader(topic(name, t), q);
  }
};

// the reply to request (guid, seq), if one has arrived
template <class T>
static bool take_reply(DataReader* r, uint64_t guid, int64_t seq, T& out) {
  T msg;
  SampleInfo info;
  while (r->take_next_sample(&msg, &info) == ReturnCode_t::RETCODE_OK) {
    if (info.valid_data && msg.guid() == guid && msg.seq() == seq) {
      out = msg;
      return true;
    }
  }
  return false;
}

static bool matched(DataWriter* w, DataReader* r) {
  PublicationMatchedStatus ws;
  SubscriptionMatchedStatus rs;
  w->get_publication_matched_status(ws);
  r->get_subscription_matched_status(rs);
  return ws.current_count > 0 && rs.current_count > 0;
}

int main(int argc, char** argv) {
  if (argc < 3) {
    std::fprintf(stderr, "usage: action_client X Y [CANCEL_AFTER_S [TIMEOUT_S [FRAME]]]\n");
    return 1;
  }
  const double x = std::atof(argv[1]), y = std::atof(argv[2]);
  const double cancel_after = argc > 3 ? std::atof(argv[3]) : 0.0;
  const double timeout = argc > 4 ? std::atof(argv[4]) : 120.0;
  const std::string frame = argc > 5 ? argv[5] : "map";
  const char* dom = std::getenv("ROS_DOMAIN_ID");
  DomainParticipant* dp =
      DomainParticipantFactory::get_instance()->create_participant(dom ? std::atoi(dom) : 0, PARTICIPANT_QOS_DEFAULT);
  if (!dp) return 2;
  Endpoints e{dp, dp->create_publisher(PUBLISHER_QOS_DEFAULT), dp->create_subscriber(SUBSCRIBER_QOS_DEFAULT),
              DATAWRITER_QOS_DEFAULT, DATAREADER_QOS_DEFAULT};
  // services and feedback: ROS 2's default profile (reliable, volatile, keep last 10)
  e.wq.reliability().kind = RELIABLE_RELIABILITY_QOS;
  e.wq.durability().kind = VOLATILE_DURABILITY_QOS;
  e.wq.history().kind = KEEP_LAST_HISTORY_QOS;
  e.wq.history().depth = 10;
  e.rq.reliability().kind = RELIABLE_RELIABILITY_QOS;
  e.rq.durability().kind = VOLATILE_DURABILITY_QOS;
  e.rq.history().kind = KEEP_LAST_HISTORY_QOS;
  e.rq.history().depth = 10;
  DataReaderQos status_q = e.rq;  // the status topic: transient local, keep last 1
  status_q.durability().kind = TRANSIENT_LOCAL_DURABILITY_QOS;
  status_q.history().depth = 1;
  DataReaderQos feedback_q = e.rq;
  feedback_q.history().depth = 100;

  TypeSupport send_rq(new act::NavigateToPose_SendGoal_Request_PubSubType());
  TypeSupport send_rr(new act::NavigateToPose_SendGoal_Response_PubSubType());
  TypeSupport res_rq(new act::NavigateToPose_GetResult_Request_PubSubType());
  TypeSupport res_rr(new act::NavigateToPose_GetResult_Response_PubSubType());
  TypeSupport can_rq(new srv::CancelGoal_Request_PubSubType());
  TypeSupport can_rr(new srv::CancelGoal_Response_PubSubType());
  TypeSupport fb_t(new act::NavigateToPose_FeedbackMessage_PubSubType());
  TypeSupport st_t(new action_msgs::msg::dds_::GoalStatusArray_PubSubType());
  const std::string base = "navigate_to_pose/_action/";
  DataWriter* send_w = e.writer("rq/" + base + "send_goalRequest", send_rq);
  DataReader* send_r = e.reader("rr/" + base + "send_goalReply", send_rr, e.rq);
  DataWriter* res_w = e.writer("rq/" + base + "get_resultRequest", res_rq);
  DataReader* res_r = e.reader("rr/" + base + "get_resultReply", res_rr, e.rq);
  DataWriter* can_w = e.writer("rq/" + base + "cancel_goalRequest", can_rq);
  DataReader* can_r = e.reader("rr/" + base + "cancel_goalReply", can_rr, e.rq);
  DataReader* fb_r = e.reader("rt/" + base + "feedback", fb_t, feedback_q);
  DataReader* st_r = e.reader("rt/" + base + "status", st_t, status_q);
  if (!send_w || !send_r || !res_w || !res_r || !can_w || !can_r || !fb_r || !st_r) return 3;
  std::printf("up\n");
  std::fflush(stdout);

  while (!(matched(send_w, send_r) && matched(res_w, res_r) && matched(can_w, can_r))) {
    if (since_start() > 30.0) return 4;
    sleep_ms(50);
  }
  sleep_ms(300);  // the server's reply writers match this client's readers too
  std::mt19937_64 rng(std::random_device{}());
  const uint64_t guid = rng();
  std::array<uint8_t, 16> goal_id;
  for (auto& b : goal_id) b = static_cast<uint8_t>(rng());

  act::NavigateToPose_SendGoal_Request_ goal;
  goal.guid(guid);
  goal.seq(1);
  goal.goal_id().uuid(goal_id);
  goal.goal().pose().header().frame_id(frame);
  goal.goal().pose().pose().position().x(x);
  goal.goal().pose().pose().position().y(y);
  goal.goal().pose().pose().orientation().w(1.0);
  send_w->write(&goal);
  act::NavigateToPose_SendGoal_Response_ accepted;
  while (!take_reply(send_r, guid, 1, accepted)) {
    if (since_start() > timeout) return 5;
    sleep_ms(10);
  }
  std::printf("accepted %d\n", accepted.accepted() ? 1 : 0);
  std::fflush(stdout);
  const double t_accepted = since_start();

  act::NavigateToPose_GetResult_Request_ ask;
  ask.guid(guid);
  ask.seq(2);
  ask.goal_id().uuid(goal_id);
  res_w->write(&ask);
  bool canceled = false;
  int last_status = -1;
  act::NavigateToPose_GetResult_Response_ result;
  while (!take_reply(res_r, guid, 2, result)) {
    if (since_start() > timeout) return 5;
    act::NavigateToPose_FeedbackMessage_ fb;
    SampleInfo info;
    while (fb_r->take_next_sample(&fb, &info) == ReturnCode_t::RETCODE_OK) {
      if (!info.valid_data || fb.goal_id().uuid() != goal_id) continue;
      const auto& p = fb.feedback().current_pose().pose().position();
      std::printf("feedback %.3f %.4f %.4f %.4f\n", since_start(), fb.feedback().distance_remaining(), p.x(), p.y());
    }
    action_msgs::msg::dds_::GoalStatusArray_ st;
    while (st_r->take_next_sample(&st, &info) == ReturnCode_t::RETCODE_OK) {
      if (!info.valid_data) continue;
      for (const auto& s : st.status_list())
        if (s.goal_info().goal_id().uuid() == goal_id) last_status = s.status();
    }
    if (cancel_after > 0 && !canceled && since_start() - t_accepted > cancel_after) {
      srv::CancelGoal_Request_ cancel;
      cancel.guid(guid);
      cancel.seq(3);
      cancel.goal_info().goal_id().uuid(goal_id);
      can_w->write(&cancel);
      srv::CancelGoal_Response_ reply;
      while (!take_reply(can_r, guid, 3, reply)) {
        if (since_start() > timeout) return 5;
        sleep_ms(10);
      }
      std::printf("cancel %d %zu\n", static_cast<int>(reply.return_code()), reply.goals_canceling().size());
      canceled = true;
    }
    std::fflush(stdout);
    sleep_ms(20);
  }
  sleep_ms(200);  // the terminal status, published with the result
  action_msgs::msg::dds_::GoalStatusArray_ st;
  SampleInfo info;
  while (st_r->take_next_sample(&st, &info) == ReturnCode_t::RETCODE_OK) {
    if (!info.valid_data) continue;
    for (const auto& s : st.status_list())
      if (s.goal_info().goal_id().uuid() == goal_id) last_status = s.status();
  }
  std::printf("status %d\n", last_status);
  std::printf("result %d %u %s\n", static_cast<int>(result.status()), static_cast<unsigned>(result.result().error_code()),
              result.result().error_msg().c_str());
  std::fflush(stdout);
  dp->delete_contained_entities();
  DomainParticipantFactory::get_instance()->delete_participant(dp);
  return 0;
}

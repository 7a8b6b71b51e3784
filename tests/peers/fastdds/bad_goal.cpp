// Sends one NavigateToPose SendGoal request of the wrong layout (bad_goal.idl: an 8-byte goal id) to
// /navigate_to_pose and prints the reply: "reply A" (A: accepted 0/1) or "no reply" after 10 s. Written for
// hybridnav's malformed-request test.   usage: bad_goal   (domain: ROS_DOMAIN_ID)
#include <chrono>
#include <cstdio>
#include <cstdlib>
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

#include "bad_goalPubSubTypes.h"

using namespace eprosima::fastdds::dds;
namespace act = nav2_msgs::action::dds_;
using Clock = std::chrono::steady_clock;

int main() {
  const char* dom = std::getenv("ROS_DOMAIN_ID");
  DomainParticipant* dp =
      DomainParticipantFactory::get_instance()->create_participant(dom ? std::atoi(dom) : 0, PARTICIPANT_QOS_DEFAULT);
  if (!dp) return 2;
  TypeSupport rq_t(new act::NavigateToPose_SendGoal_Request_PubSubType());
  TypeSupport rr_t(new act::NavigateToPose_SendGoal_Response_PubSubType());
  rq_t.register_type(dp);
  rr_t.register_type(dp);
  Topic* rq = dp->create_topic("rq/navigate_to_pose/_action/send_goalRequest", rq_t.get_type_name(), TOPIC_QOS_DEFAULT);
  Topic* rr = dp->create_topic("rr/navigate_to_pose/_action/send_goalReply", rr_t.get_type_name(), TOPIC_QOS_DEFAULT);
  DataWriterQos wq = DATAWRITER_QOS_DEFAULT;
  wq.reliability().kind = RELIABLE_RELIABILITY_QOS;
  wq.history().kind = KEEP_LAST_HISTORY_QOS;
  wq.history().depth = 10;
  DataReaderQos q = DATAREADER_QOS_DEFAULT;
  q.reliability().kind = RELIABLE_RELIABILITY_QOS;
  q.history().kind = KEEP_LAST_HISTORY_QOS;
  q.history().depth = 10;
  DataWriter* w = dp->create_publisher(PUBLISHER_QOS_DEFAULT)->create_datawriter(rq, wq);
  DataReader* r = dp->create_subscriber(SUBSCRIBER_QOS_DEFAULT)->create_datareader(rr, q);
  if (!w || !r) return 3;
  const auto t0 = Clock::now();
  auto since = [&] { return std::chrono::duration<double>(Clock::now() - t0).count(); };
  PublicationMatchedStatus ws;
  SubscriptionMatchedStatus rs;
  do {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
    w->get_publication_matched_status(ws);
    r->get_subscription_matched_status(rs);
    if (since() > 30.0) return 4;
  } while (ws.current_count == 0 || rs.current_count == 0);
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  act::NavigateToPose_SendGoal_Request_ bad;
  bad.guid(0x1234567890abcdefULL);
  bad.seq(7);
  bad.goal_id(std::vector<uint8_t>{1, 2, 3, 4, 5, 6, 7, 8});
  bad.x(1.0);
  bad.y(1.0);
  bad.frame_id("map");
  w->write(&bad);
  const double sent = since();
  act::NavigateToPose_SendGoal_Response_ reply;
  SampleInfo info;
  while (since() - sent < 10.0) {
    while (r->take_next_sample(&reply, &info) == ReturnCode_t::RETCODE_OK) {
      if (info.valid_data && reply.guid() == bad.guid() && reply.seq() == 7) {
        std::printf("reply %d\n", reply.accepted() ? 1 : 0);
        return 0;
      }
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  std::printf("no reply\n");
  return 0;
}
